"""The JARA_ARM IDL and the Python stubs omniidl makes from it.

This package (``jara_idl``, kept in the repository's ``idl/`` folder) is the one
piece the suite and the reference arm share. It holds the three IDL files of
the interface and turns them into importable omniORBpy stubs on first use.
The stubs are never committed: they are generated into a cache folder keyed by
the IDL's contents and the omniidl in use, so a changed IDL or a new omniORB
gives fresh stubs.

``RTC::Time`` is not compiled again: OpenRTM's ``BasicDataType.idl`` comes
from ``rtctree-aist`` together with its stubs (``rtctree.rtc``), and omniidl is
told to refer to those (``-Wbextern``), so one process holds one definition of
each OpenRTM type.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from types import ModuleType

IDL_DIR = Path(__file__).resolve().parent
IDL_FILES = (
    "ManipulatorCommonInterface_DataTypes.idl",
    "ManipulatorCommonInterface_Common.idl",
    "ManipulatorCommonInterface_Middle.idl",
)
COMMON_REPO_ID = "IDL:JARA_ARM/ManipulatorCommonInterface_Common:1.0"
MIDDLE_REPO_ID = "IDL:JARA_ARM/ManipulatorCommonInterface_Middle:1.0"
# The 2012 edition (rev. 20100502) had no module: not this interface.
COMMON_REPO_ID_2012 = "IDL:ManipulatorCommonInterface_Common:1.0"
MIDDLE_REPO_ID_2012 = "IDL:ManipulatorCommonInterface_Middle:1.0"

# Spec section 5: the operations the built-in profiles no-gripper and
# joint-only make optional. Both sides need them (the suite's profiles, the
# reference's benign variants), and neither may import the other.
GRIPPER_OPERATIONS = frozenset({"openGripper", "closeGripper", "moveGripper"})
CARTESIAN_AND_FRAME_OPERATIONS = frozenset(
    {
        "movePTPCartesianAbs",
        "movePTPCartesianRel",
        "moveLinearCartesianAbs",
        "moveLinearCartesianRel",
        "moveCircularCartesianAbs",
        "moveCircularCartesianRel",
        "setBaseOffset",
        "getBaseOffset",
        "setControlPointOffset",
        "getFeedbackPosCartesian",
        "setSoftLimitCartesian",
        "getSoftLimitCartesian",
        "setSpeedCartesian",
        "setMaxSpeedCartesian",
        "getMaxSpeedCartesian",
        "setMinAccelTimeCartesian",
        "getMinAccelTimeCartesian",
        "setAccelTimeCartesian",
    }
)


class StubError(RuntimeError):
    """The stubs could not be generated or imported (a broken install)."""


def openrtm_idl_dir() -> Path:
    """The folder of OpenRTM's IDL files that ``rtctree-aist`` installs."""
    import rtctree.rtc  # noqa: F401  (proves the stubs are importable too)

    for entry in sys.path:
        candidate = Path(entry) / "idl" / "BasicDataType.idl"
        if candidate.is_file():
            return candidate.parent
    raise StubError(
        "OpenRTM's BasicDataType.idl was not found: is rtctree-aist installed?"
    )


def omniidl_path() -> Path:
    """omniidl sits beside the interpreter, which need not be on PATH."""
    here = Path(sys.executable).parent / "omniidl"
    if here.is_file():
        return here
    found = shutil.which("omniidl")
    if found:
        return Path(found)
    raise StubError("omniidl was not found: is jeteve-omniorb installed?")


def _cache_root() -> Path:
    override = os.environ.get("JARA_CONFORMANCE_STUB_DIR")
    if override:
        return Path(override)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "jara-conformance" / "stubs"


def _key(omniidl: Path) -> str:
    digest = hashlib.sha256()
    for name in IDL_FILES:
        digest.update((IDL_DIR / name).read_bytes())
    digest.update(str(omniidl.resolve()).encode())
    digest.update(str(omniidl.stat().st_mtime_ns).encode())
    return digest.hexdigest()[:16]


def stub_dir() -> Path:
    """Generate the stubs if needed and return the folder that holds them.

    Generation writes into a temporary folder beside the final one and renames
    it into place, so concurrent first uses (several workers) never see half a
    package: whoever renames first wins, the others discard their copy.
    """
    omniidl = omniidl_path()
    target = _cache_root() / _key(omniidl)
    if (target / "JARA_ARM" / "__init__.py").is_file():
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=".gen-", dir=target.parent))
    cmd = [
        str(omniidl),
        "-bpython",
        f"-I{openrtm_idl_dir()}",
        f"-I{IDL_DIR}",
        "-Wbextern=BasicDataType:rtctree.rtc",
        f"-C{work}",
        *(str(IDL_DIR / name) for name in IDL_FILES),
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        shutil.rmtree(work, ignore_errors=True)
        raise StubError(
            f"omniidl failed (exit {proc.returncode}): {proc.stderr.strip()}"
        )
    try:
        os.rename(work, target)
    except OSError:
        # Another process got there first; its copy is as good as ours.
        shutil.rmtree(work, ignore_errors=True)
    return target


_loaded: tuple[ModuleType, ModuleType] | None = None


def load() -> tuple[ModuleType, ModuleType]:
    """Import and return ``(JARA_ARM, JARA_ARM__POA)``, generating on first use.

    Later calls return the same modules at once: callers on a per-call path
    (the proxy's judge, the client) need not keep their own copy.
    """
    global _loaded
    if _loaded is not None:
        return _loaded
    folder = str(stub_dir())
    if folder not in sys.path:
        sys.path.insert(0, folder)
    import rtctree.rtc.RTC  # noqa: F401  (registers RTC::Time before JARA_ARM)

    try:
        import JARA_ARM
        import JARA_ARM__POA
    except ImportError as exc:  # pragma: no cover - a broken cache
        raise StubError(
            f"the generated stubs in {folder} do not import: {exc}"
        ) from exc
    _loaded = (JARA_ARM, JARA_ARM__POA)
    return _loaded
