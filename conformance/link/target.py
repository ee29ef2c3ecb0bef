"""Turn the address of an arm into checked object references.

An address is a reference (``IOR:…``, ``corbaloc:…``, ``corbaname:…``), a
file holding one (``file:PATH``), or a target file in the two-line format
``jara-conform serve`` writes. :func:`open_target` resolves each reference,
asks the object under the call deadline whether it is the JARA_ARM interface
it was given as, and when it is not, says what it is instead: the other JARA
interface, the 2012 edition, an RT component, a naming context, or whatever
type its IOR names. Every failure is a :class:`TargetError` whose ``kind``
the command line maps to its message and exit status.
"""

from __future__ import annotations

import urllib.parse
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jara_idl
import omniORB
import omniORB.URI
from omniORB import CORBA

from conformance.link.client import describe_exception
from conformance.link.orb import client_orb

TARGET_ERROR_KINDS = (
    "bad_reference",
    "bad_file",
    "unreachable",
    "timeout",
    "no_object",
    "wrong_interface",
    "edition_2012",
    "naming",
)
_SCHEMES = ("IOR:", "corbaloc:", "corbaname:")
_TARGET_FILE_KEYS = ("common", "middle", "rtc")  # rtc: written by serve --servo
RTOBJECT_REPO_ID = "IDL:omg.org/RTC/RTObject:1.0"
NAMING_CONTEXT_REPO_ID = "IDL:omg.org/CosNaming/NamingContext:1.0"
_NAMES = {"common": "Common", "middle": "Middle"}
_REPO_IDS = {"common": jara_idl.COMMON_REPO_ID, "middle": jara_idl.MIDDLE_REPO_ID}
_REF_SHOWN_CHARS = 60  # an IOR is long; messages show its start


class TargetError(Exception):
    """The target cannot be used; ``kind`` is one of TARGET_ERROR_KINDS."""

    def __init__(self, kind: str, message: str) -> None:
        if kind not in TARGET_ERROR_KINDS:
            raise ValueError(f"unknown TargetError kind {kind!r}")
        super().__init__(message)
        self.kind = kind
        self.message = message

    def __str__(self) -> str:
        return self.message


def _shown(ref: str) -> str:
    ref = ref.strip()
    if len(ref) <= _REF_SHOWN_CHARS:
        return ref
    return ref[:_REF_SHOWN_CHARS] + "…"


def _scheme(ref: str) -> str | None:
    lowered = ref.lower()
    for scheme in _SCHEMES:
        if lowered.startswith(scheme.lower()):
            return scheme
    return None


def _file_path(ref: str) -> Path:
    rest = ref[len("file:") :]
    if rest.startswith("//"):  # the URL form file:///abs/path
        rest = urllib.parse.unquote(rest[2:])
    return Path(rest).expanduser()


def _read_text(path: Path, what: str) -> str:
    try:
        # utf-8-sig: a file an editor saved with a byte order mark reads too.
        return path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise TargetError("bad_file", f"{what} {path} does not exist") from None
    except IsADirectoryError:
        raise TargetError("bad_file", f"{what} {path} is a folder") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise TargetError("bad_file", f"{what} {path} cannot be read: {exc}") from None


def read_reference(ref: str) -> str:
    """The object reference ``ref`` stands for.

    ``IOR:…``, ``corbaloc:…`` and ``corbaname:…`` are returned as they are
    (stripped); ``file:PATH`` gives the reference the file holds.
    """
    text = ref.strip()
    if not text:
        raise TargetError("bad_reference", "the reference is empty")
    if _scheme(text):
        return text
    if text.lower().startswith("file:"):
        path = _file_path(text)
        content = _read_text(path, "reference file").strip()
        if not content:
            raise TargetError("bad_file", f"reference file {path} is empty")
        if _scheme(content) and "\n" not in content:
            return content
        first = content.splitlines()[0].strip()
        if first.partition(":")[0].strip() in _TARGET_FILE_KEYS:
            raise TargetError(
                "bad_file",
                f"{path} is a target file ('common: REF' lines): give it with "
                f"--target-file {path}",
            )
        raise TargetError(
            "bad_file",
            f"reference file {path} does not hold one IOR:, corbaloc: or "
            f"corbaname: reference (it starts {_shown(first)!r})",
        )
    hint = ""
    if Path(text).expanduser().is_file():
        hint = f"; to read it from that file, write file:{text}"
    raise TargetError(
        "bad_reference",
        f"{_shown(text)!r} is not a reference: expected IOR:…, corbaloc:…, "
        f"corbaname:… or file:PATH{hint}",
    )


def read_target_file(path: str) -> tuple[str, str | None]:
    """``(common_ref, middle_ref or None)`` from a file of ``common: REF`` and
    ``middle: REF`` lines (as ``jara-conform serve`` writes; an ``rtc:`` line
    is allowed and not used here)."""
    file = Path(path).expanduser()
    text = _read_text(file, "target file")
    found: dict[str, str] = {}
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        key, sep, value = line.partition(":")
        key = key.strip()
        if _scheme(line) or line.lower().startswith("file:"):
            raise TargetError(
                "bad_file",
                f"target file {file} line {number} is a bare reference; the "
                f"format is 'common: REF' and 'middle: REF' lines (for one "
                f"reference in a file, use --common file:{file})",
            )
        if not sep or key not in _TARGET_FILE_KEYS:
            raise TargetError(
                "bad_file",
                f"target file {file} line {number}: expected 'common: REF' or "
                f"'middle: REF', not {_shown(line)!r}",
            )
        if key in found:
            raise TargetError(
                "bad_file", f"target file {file} line {number}: a second {key!r} line"
            )
        found[key] = value.strip()
    if "common" not in found:
        raise TargetError("bad_file", f"target file {file} has no 'common: REF' line")
    refs = {}
    for key in ("common", "middle"):
        if key not in found:
            continue
        try:
            refs[key] = read_reference(found[key])
        except TargetError as exc:
            raise TargetError(
                "bad_file", f"target file {file}, {key!r} line: {exc.message}"
            ) from None
    return refs["common"], refs.get("middle")


@dataclass
class Target:
    """The arm under test: its references as given and the narrowed objects."""

    common_ref: str
    middle_ref: str | None
    common: Any
    middle: Any | None


def _timeout_ms(deadline_s: float) -> int:
    return max(1, round(deadline_s * 1000))


def _unreachable(exc: CORBA.SystemException, what: str, ref: str) -> TargetError:
    """The TargetError for a system exception met while reaching an object."""
    described = describe_exception(exc)
    timed_out = isinstance(exc, CORBA.TIMEOUT) or (
        isinstance(exc, CORBA.TRANSIENT) and exc.minor == omniORB.TRANSIENT_CallTimedout
    )
    if timed_out:
        return TargetError(
            "timeout", f"{what} {_shown(ref)} did not answer in time ({described})"
        )
    if isinstance(exc, CORBA.TRANSIENT):
        if exc.minor == omniORB.TRANSIENT_ConnectFailed:
            return TargetError(
                "unreachable",
                f"{what} {_shown(ref)} cannot be reached: the connection was "
                f"refused or there is no route to its host ({described})",
            )
        return TargetError(
            "unreachable", f"{what} {_shown(ref)} cannot be reached ({described})"
        )
    if isinstance(exc, CORBA.COMM_FAILURE):
        return TargetError(
            "unreachable",
            f"{what} {_shown(ref)}: the connection failed during the call "
            f"({described})",
        )
    if isinstance(exc, CORBA.OBJECT_NOT_EXIST):
        return TargetError(
            "no_object",
            f"{what} {_shown(ref)}: no such object there (the server answers, "
            f"but holds no object under this key; was it restarted?)",
        )
    return TargetError(
        "wrong_interface",
        f"{what} {_shown(ref)} answered with {described}: it does not behave "
        f"as a CORBA object",
    )


def _string_to_object(orb: CORBA.ORB, ref: str, what: str) -> Any:
    try:
        obj = orb.string_to_object(ref)
    except (CORBA.BAD_PARAM, CORBA.MARSHAL) as exc:
        raise TargetError(
            "bad_reference",
            f"{what} {_shown(ref)!r} is not a valid reference "
            f"({describe_exception(exc)})",
        ) from None
    if obj is None:
        raise TargetError("bad_reference", f"{what} is a nil reference")
    return obj


def _resolve_corbaname(orb: CORBA.ORB, ref: str, what: str, deadline_s: float) -> Any:
    """Resolve ``corbaname:ADDRESS[/KEY][#NAME]`` under the deadline.

    omniORB would resolve it inside string_to_object, with no deadline of
    ours; so the naming context is reached like any other object.
    """
    import CosNaming

    head, _, name_text = ref.partition("#")
    address = head[len("corbaname:") :]
    if address.lower().startswith("rir:"):
        try:
            context = orb.resolve_initial_references("NameService")
        except (CORBA.ORB.InvalidName, CORBA.SystemException):
            raise TargetError(
                "naming",
                f"{what} {_shown(ref)}: no NameService is configured for rir:; "
                f"give the naming service's address (corbaname::HOST:PORT#NAME)",
            ) from None
    else:
        if address.split("/", 1)[0] in ("", ":"):
            raise TargetError(
                "bad_reference",
                f"{what} {_shown(ref)!r} names no address: corbaname::HOST:PORT#NAME",
            )
        if "/" not in address:
            address += "/NameService"
        context = _string_to_object(orb, "corbaloc:" + address, what)
    omniORB.setClientCallTimeout(context, _timeout_ms(deadline_s))
    name_text = urllib.parse.unquote(name_text)
    if not name_text:
        return context
    try:
        name = omniORB.URI.stringToName(name_text)
    except CosNaming.NamingContext.InvalidName:
        raise TargetError(
            "naming", f"{what} {_shown(ref)}: {name_text!r} is not a valid name"
        ) from None
    naming = context._unchecked_narrow(CosNaming.NamingContext)
    try:
        return naming.resolve(name)
    except CosNaming.NamingContext.NotFound:
        raise TargetError(
            "naming",
            f"{what} {_shown(ref)}: the naming service has nothing bound "
            f"under {name_text!r}",
        ) from None
    except (CosNaming.NamingContext.CannotProceed, CosNaming.NamingContext.InvalidName):
        raise TargetError(
            "naming",
            f"{what} {_shown(ref)}: the naming service cannot resolve {name_text!r}",
        ) from None
    except CORBA.SystemException as exc:
        error = _unreachable(exc, f"the naming service of {what}", ref)
        kind = error.kind if error.kind in ("timeout", "unreachable") else "naming"
        raise TargetError(kind, error.message) from None


def _is_a(obj: Any, repo_id: str, what: str, ref: str) -> bool:
    try:
        return bool(obj._is_a(repo_id))
    except CORBA.SystemException as exc:
        raise _unreachable(exc, what, ref) from None


def _wrong_interface(obj: Any, role: str, what: str, ref: str) -> TargetError:
    """Say what the object is, since it is not the interface of ``role``."""
    other = "middle" if role == "common" else "common"
    if _is_a(obj, _REPO_IDS[other], what, ref):
        return TargetError(
            "wrong_interface",
            f"{what} {_shown(ref)}: this is the {_NAMES[other]} object, given as "
            f"{_NAMES[role]}",
        )
    for old_id in (jara_idl.COMMON_REPO_ID_2012, jara_idl.MIDDLE_REPO_ID_2012):
        if _is_a(obj, old_id, what, ref):
            return TargetError(
                "edition_2012",
                f"{what} {_shown(ref)} offers {old_id}: the 2012 edition (rev. "
                f"20100502), not this interface ({_REPO_IDS[role]}, rev. 20140205)",
            )
    if _is_a(obj, RTOBJECT_REPO_ID, what, ref):
        return TargetError(
            "wrong_interface",
            f"{what} {_shown(ref)} is an RT component (RTC::RTObject), not its "
            f"{_NAMES[role]} service: use --naming HOST:PORT --rtc PATH",
        )
    if _is_a(obj, NAMING_CONTEXT_REPO_ID, what, ref):
        return TargetError(
            "wrong_interface",
            f"{what} {_shown(ref)} is a naming service (CosNaming::NamingContext): "
            f"give the arm's name too, as corbaname::HOST:PORT#NAME",
        )
    carried = getattr(obj, "_NP_RepositoryId", "") or ""
    found = (
        f"its reference names the type {carried}"
        if carried
        else "its reference names no type (a corbaloc reference carries none)"
    )
    return TargetError(
        "wrong_interface",
        f"{what} {_shown(ref)} is not {_REPO_IDS[role]}: {found}",
    )


def _open_one(orb: CORBA.ORB, ref_text: str, role: str, deadline_s: float) -> tuple:
    what = f"the {_NAMES[role]} reference"
    ref = read_reference(ref_text)
    if _scheme(ref) == "corbaname:":
        obj = _resolve_corbaname(orb, ref, what, deadline_s)
    else:
        obj = _string_to_object(orb, ref, what)
    if obj is None:
        raise TargetError("naming", f"{what} {_shown(ref)} resolves to nil")
    omniORB.setClientCallTimeout(obj, _timeout_ms(deadline_s))
    if not _is_a(obj, _REPO_IDS[role], what, ref):
        raise _wrong_interface(obj, role, what, ref)
    jara_arm, _ = jara_idl.load()
    cls = getattr(jara_arm, f"ManipulatorCommonInterface_{_NAMES[role]}")
    narrowed = obj._unchecked_narrow(cls)  # _is_a above has checked it
    omniORB.setClientCallTimeout(narrowed, _timeout_ms(deadline_s))
    return ref, narrowed


def open_target(common_ref: str, middle_ref: str | None, deadline_s: float) -> Target:
    """Resolve, check and narrow the arm's references (raises TargetError)."""
    orb = client_orb()
    common_text, common = _open_one(orb, common_ref, "common", deadline_s)
    middle_text, middle = None, None
    if middle_ref is not None:
        middle_text, middle = _open_one(orb, middle_ref, "middle", deadline_s)
    return Target(
        common_ref=common_text, middle_ref=middle_text, common=common, middle=middle
    )
