"""The certification package: ``run --package`` and ``verify-package FILE``.

A ``.tar.gz`` of the run's reports (report.json, junit.xml, report.html,
trace.mcap) with ``manifest.json``: the SHA-256 and size of every file, the
suite's version and the hash of its own files, the target, ManipInfo, level,
profile, seed and host. ``verify-package`` recomputes every hash and says
which file was altered, added or removed, and checks that the manifest and
report.json agree and that report.json's summary follows from its rules.
Members are compared as files: directory entries are ignored and names are
taken below the root folder, so a package unpacked and re-tarred unchanged
(``tar czf p.tar.gz jara-certification``) still verifies; a link or a device
in place of a file, or a name given twice, is a finding.

A hash proves a package unaltered since it was made, not who made it: the
package is no signature.
"""

from __future__ import annotations

import hashlib
import io
import json
import platform
import posixpath
import socket
import sys
import tarfile
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from importlib import resources
from pathlib import Path

from conformance import __version__
from conformance.spec.verdicts import Verdict, worst
from conformance.suite import console

MANIFEST = "manifest.json"
MANIFEST_SCHEMA = "jara-conformance/package/1"
PACKAGE_NAME = "certification-package.tar.gz"
PACKAGED_FILES = ("report.json", "junit.xml", "report.html", "trace.mcap")
ROOT = "jara-certification"  # the one folder inside the archive
FILE_MODE = 0o644
SUITE_SOURCE_SUFFIXES = (".py", ".toml", ".j2", ".json")
EXIT_ALTERED = 1
EXIT_UNREADABLE = 2


def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def suite_hash() -> str:
    """SHA-256 over the suite's own files (path and content, sorted by path)."""
    root = resources.files("conformance")
    digest = hashlib.sha256()
    for path in sorted(_suite_files(Path(str(root)))):
        rel = path.relative_to(Path(str(root))).as_posix()
        digest.update(rel.encode() + b"\0")
        digest.update(sha256_bytes(path.read_bytes()).encode() + b"\n")
    return digest.hexdigest()


def _suite_files(root: Path) -> list[Path]:
    return [
        p
        for p in root.rglob("*")
        if p.is_file()
        and p.suffix in SUITE_SOURCE_SUFFIXES
        and "__pycache__" not in p.parts
    ]


def build_manifest(report: dict, files: dict[str, bytes]) -> dict:
    return {
        "schema": MANIFEST_SCHEMA,
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "suite": {
            "name": "jara-conformance",
            "version": __version__,
            "sha256": suite_hash(),
        },
        "target": {
            "common": report["target"]["common"],
            "middle": report["target"]["middle"],
        },
        "manip_info": report["target"].get("manip_info"),
        "level": report["level"],
        "profile": report["profile"],
        "seed": report["seed"],
        "started": report["started"],
        "summary": report["summary"],
        "host": {
            "name": socket.gethostname(),
            "platform": platform.platform(),
            "python": sys.version.split()[0],
        },
        "files": {
            name: {"sha256": sha256_bytes(data), "size": len(data)}
            for name, data in files.items()
        },
    }


def _add(tar: tarfile.TarFile, name: str, data: bytes, mtime: float) -> None:
    info = tarfile.TarInfo(f"{ROOT}/{name}")
    info.size = len(data)
    info.mode = FILE_MODE
    info.mtime = int(mtime)
    tar.addfile(info, io.BytesIO(data))


def write_package(folder: Path, report: dict) -> Path:
    """Pack the reports of ``folder`` into ``folder/PACKAGE_NAME``."""
    files = {
        name: (folder / name).read_bytes()
        for name in PACKAGED_FILES
        if (folder / name).is_file()
    }
    manifest = build_manifest(report, files)
    path = folder / PACKAGE_NAME
    tmp = folder / f".{PACKAGE_NAME}.part"
    now = time.time()
    with tarfile.open(tmp, "w:gz") as tar:
        _add(tar, MANIFEST, json.dumps(manifest, indent=2).encode() + b"\n", now)
        for name, data in files.items():
            _add(tar, name, data, now)
    tmp.chmod(FILE_MODE)
    tmp.replace(path)
    return path


# -- verifying -------------------------------------------------------------------


class PackageError(Exception):
    """The file is no readable package (one clear line)."""


@dataclass
class Archive:
    """What a package holds, compared as files.

    ``files``: each regular file's bytes by its name below the root folder
    (``jara-certification/report.json`` and ``./report.json`` are both
    ``report.json``): a package re-tarred by hand, with or without directory
    entries, reads the same. Directory entries are not files and are left out.
    ``odd``: what else the archive holds, one sentence each (a link or a
    device in place of a file, a name given twice).
    """

    files: dict[str, bytes] = field(default_factory=dict)
    odd: dict[str, str] = field(default_factory=dict)  # name -> sentence


def member_name(name: str) -> str:
    """A member's name as a file of the package: below the root folder,
    without ``./`` or a trailing ``/`` ("" for the root folder itself)."""
    name = posixpath.normpath(name.replace("\\", "/")) if name else ""
    while name.startswith("./"):
        name = name[2:]
    if name in (".", ROOT):
        return ""
    if name.startswith(f"{ROOT}/"):
        name = name[len(ROOT) + 1 :]
    return name


def _kind(member: tarfile.TarInfo) -> str:
    if member.issym():
        return f"symbolic link to {member.linkname}"
    if member.islnk():
        return f"hard link to {member.linkname}"
    if member.isfifo():
        return "named pipe"
    if member.ischr() or member.isblk():
        return "device"
    return "special member"


def read_archive(path: str | Path) -> Archive:
    """The package's files (directory entries ignored) and what else it holds."""
    try:
        tar = tarfile.open(path, "r:gz")
    except (OSError, tarfile.TarError) as exc:
        raise PackageError(f"{path} is not a readable .tar.gz: {exc}") from exc
    archive = Archive()
    copies: dict[str, int] = {}
    with tar:
        try:
            members = tar.getmembers()
            for member in members:
                if member.isdir():
                    continue  # a folder is no file: re-tarring adds them
                name = member_name(member.name)
                copies[name] = copies.get(name, 0) + 1
                if not member.isfile():
                    archive.odd[name] = f"{name} is a {_kind(member)}, not a file"
                    continue
                extracted = tar.extractfile(member)
                archive.files[name] = extracted.read() if extracted else b""
        except (OSError, tarfile.TarError, EOFError) as exc:
            raise PackageError(f"{path} is damaged: {exc}") from exc
    for name, count in sorted(copies.items()):
        if count > 1:
            archive.odd[name] = (
                f"{name} is in the archive {count} times (which copy is meant?)"
            )
    return archive


def read_package(path: str | Path) -> dict[str, bytes]:
    """The regular files of the archive, by name below its root folder."""
    return read_archive(path).files


@dataclass
class Differences:
    """The archive's files against the manifest's list, by name."""

    altered: list[str] = field(default_factory=list)
    removed: list[str] = field(default_factory=list)
    added: list[str] = field(default_factory=list)

    def tally(self) -> str:
        """ "2 files differ: 1 altered, 1 added", or "" when the files match."""
        parts = [
            f"{len(names)} {what}"
            for what, names in (
                ("altered", self.altered),
                ("removed", self.removed),
                ("added", self.added),
            )
            if names
        ]
        total = len(self.altered) + len(self.removed) + len(self.added)
        if not total:
            return ""
        noun = "file differs" if total == 1 else "files differ"
        return f"{total} {noun}: " + ", ".join(parts)


def compare_files(
    files: dict[str, bytes], listed: dict, odd: dict[str, str]
) -> tuple[Differences, list[str]]:
    """Each file the manifest lists against the archive's file of that name;
    the sentences name every file that was altered, removed or added."""
    diff = Differences()
    findings = []
    for name, entry in listed.items():
        if name not in files:
            if name not in odd:  # a link in its place is said already
                diff.removed.append(name)
                findings.append(f"{name} was removed (the manifest lists it)")
            continue
        data = files[name]
        entry = entry if isinstance(entry, dict) else {}
        if sha256_bytes(data) != entry.get("sha256"):
            diff.altered.append(name)
            findings.append(
                f"{name} was altered: {len(data)} bytes, SHA-256 "
                f"{sha256_bytes(data)[:16]}…; the manifest says "
                f"{entry.get('size')} bytes, {str(entry.get('sha256'))[:16]}…"
            )
    for name in sorted(set(files) - set(listed) - {MANIFEST}):
        diff.added.append(name)
        findings.append(f"{name} was added (the manifest does not list it)")
    return diff, findings


def check(path: str | Path) -> tuple[Differences, list[str]]:
    """The package's differences from its manifest and every finding, one
    sentence each ([] if intact)."""
    archive = read_archive(path)
    files = archive.files
    if MANIFEST not in files:
        raise PackageError(f"{path} holds no {MANIFEST}: it is not a package")
    try:
        manifest = json.loads(files[MANIFEST])
    except ValueError as exc:
        return Differences(), [
            f"{MANIFEST} is not JSON any more ({exc}): it was altered"
        ]
    if not isinstance(manifest, dict) or manifest.get("schema") != MANIFEST_SCHEMA:
        return Differences(), [
            f"{MANIFEST} is not a manifest of schema {MANIFEST_SCHEMA}"
        ]
    listed = manifest.get("files")
    if not isinstance(listed, dict):
        return Differences(), [f"{MANIFEST} lists no files: it was altered"]
    diff, findings = compare_files(files, listed, archive.odd)
    findings = list(archive.odd.values()) + findings
    if "report.json" in files:
        findings += _check_report(manifest, files["report.json"])
    return diff, findings


def verify(path: str | Path) -> list[str]:
    """What is wrong with the package: one sentence per finding, [] if intact.

    Files are compared as files: directory entries are ignored, and each
    altered, removed or added file is named.
    """
    return check(path)[1]


def _check_report(manifest: dict, data: bytes) -> list[str]:
    """report.json against the manifest, and its summary against its rules."""
    try:
        report = json.loads(data)
    except ValueError:
        return ["report.json is not JSON"]
    findings = []
    pairs = {
        "target": (manifest.get("target"), _pick(report.get("target"))),
        "manip_info": (
            manifest.get("manip_info"),
            (report.get("target") or {}).get("manip_info"),
        ),
        "level": (manifest.get("level"), report.get("level")),
        "profile": (manifest.get("profile"), report.get("profile")),
        "seed": (manifest.get("seed"), report.get("seed")),
        "summary": (manifest.get("summary"), report.get("summary")),
    }
    for key, (in_manifest, in_report) in pairs.items():
        if in_manifest != in_report:
            findings.append(f"the manifest and report.json disagree on {key}")
    rules = report.get("rules") or []
    for rule in rules:
        cases = rule.get("cases") or []
        # A rule with a reason of its own (deselected, no case, not given a
        # Middle object) is not the aggregate of its cases.
        if (
            cases
            and not rule.get("message")
            and worst(c.get("verdict") for c in cases).value != rule.get("verdict")
        ):
            findings.append(
                f"report.json: {rule.get('id')} is {rule.get('verdict')!r}, "
                "which is not the worst of its cases"
            )
    counts = {v.value: 0 for v in Verdict}
    for rule in rules:
        if rule.get("verdict") in counts:
            counts[rule["verdict"]] += 1
    summary = report.get("summary") or {}
    if summary.get("counts") != counts:
        findings.append("report.json: the summary's counts do not match its rules")
    broken = counts["fail"] + counts["error"]
    if summary.get("conformant") and (broken or not summary.get("completed")):
        findings.append(
            "report.json: the summary says conformant, but rules failed or the "
            "run did not complete"
        )
    if summary.get("certifiable") and not summary.get("conformant"):
        findings.append("report.json: certifiable without being conformant")
    return findings


def _pick(target: dict | None) -> dict:
    target = target or {}
    return {"common": target.get("common"), "middle": target.get("middle")}


def verify_command(path: str) -> int:
    """0 intact, 1 altered (each finding said), 2 not a readable package."""
    try:
        diff, findings = check(path)
        manifest = json.loads(read_package(path)[MANIFEST])
    except PackageError as exc:
        console.line(f"jara-conform verify-package: {exc}", err=True)
        return EXIT_UNREADABLE
    except ValueError:
        manifest = {}
    if not isinstance(manifest, dict):
        manifest = {}
    suite = manifest.get("suite") or {}
    if findings:
        tally = diff.tally()
        console.line(f"{path}: ALTERED" + (f" ({tally})" if tally else ""))
        for finding in findings:
            console.line(f"  - {finding}")
        return EXIT_ALTERED
    files = manifest.get("files", {})
    console.line(f"{path}: intact ({len(files)} files match the manifest)")
    info = manifest.get("manip_info") or {}
    summary = manifest.get("summary") or {}
    profile = (manifest.get("profile") or {}).get("name")
    console.line(
        f"  arm {info.get('manufactur', '?')} {info.get('type', '?')}, level "
        f"{manifest.get('level')}, profile {profile}"
        f", seed {manifest.get('seed')}, conformant {summary.get('conformant')}, "
        f"certifiable {summary.get('certifiable')}"
    )
    here = suite_hash()
    same = "the same as" if suite.get("sha256") == here else "not the same as"
    console.line(
        f"  made by jara-conformance {suite.get('version')} (suite hash "
        f"{str(suite.get('sha256'))[:16]}…), {same} this suite ({__version__}, "
        f"{here[:16]}…), on host {(manifest.get('host') or {}).get('name')}"
    )
    return 0
