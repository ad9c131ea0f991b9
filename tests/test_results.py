"""What the README and docs cite is made by benchmarks/reproduce.sh, and every results JSON
outside the archive says where it came from."""

import fnmatch
import json
import re
from pathlib import Path

ROOT = Path(__file__).parents[1]
RESULTS = ROOT / "results"
CITED = re.compile(r"results/[-\w./*{},\[\]<>|]+")


def makes_patterns() -> list[str]:
    text = (ROOT / "benchmarks" / "reproduce.sh").read_text()
    out = []
    for line in text.splitlines():
        m = re.match(r"\s*# makes: (.+)", line)
        if m:
            out += m.group(1).split()
    return out


def cited() -> dict[str, list[str]]:
    """Every results path the README and docs/ name, outside the archive -> where."""
    found: dict[str, list[str]] = {}
    for doc in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for token in CITED.findall(doc.read_text()):
            token = token.rstrip(".,;:)`")
            if token.startswith("results/archive") or token in ("results/", "results/README.md"):
                continue
            found.setdefault(token, []).append(doc.name)
    return found


def as_glob(token: str) -> str:
    """A cited name with placeholders (ENV, [-MODEL], {json,md}) as a glob."""
    return re.sub(r"\[[^\]]*\]|\{[^}]*\}|<[^>]*>|[A-Z]{2,}", "*", token)


def test_every_cited_results_file_has_a_producer_in_reproduce_sh():
    patterns = makes_patterns()
    assert patterns, "reproduce.sh names what it makes on '# makes:' lines"
    orphans = []
    for token, where in cited().items():
        glob = as_glob(token)
        folder = token if token.endswith("/") else token + "/"
        if any(p.startswith(folder) for p in patterns):  # a folder: some step writes into it
            continue
        made = any(
            fnmatch.fnmatch(token, p) or fnmatch.fnmatch(glob, p) or fnmatch.fnmatch(p, glob)
            for p in patterns
        )
        if not made:
            orphans.append(f"{token} (cited in {', '.join(sorted(set(where)))})")
    assert not orphans, "no producer in reproduce.sh:\n" + "\n".join(orphans)


def test_every_cited_concrete_results_file_exists():
    missing = [
        t
        for t, where in cited().items()
        if as_glob(t) == t and "*" not in t and not t.endswith("/") and not (ROOT / t).exists()
    ]
    assert not missing, missing


def test_every_results_json_outside_the_archive_records_its_provenance():
    bare = []
    for f in sorted(RESULTS.rglob("*.json")):
        if "archive" in f.relative_to(RESULTS).parts:
            continue
        doc = json.loads(f.read_text())
        prov = doc.get("provenance") if isinstance(doc, dict) else None
        if not isinstance(prov, dict) or not prov.get("git_commit") or not prov.get("cpu"):
            bare.append(str(f.relative_to(ROOT)))
    assert not bare, "no provenance (commit and CPU):\n" + "\n".join(bare)


def test_every_archived_entry_says_why():
    listed = (RESULTS / "archive" / "README.md").read_text()
    for entry in (RESULTS / "archive" / "former-envs").iterdir():
        assert f"`{entry.name}`" in listed, entry.name


def test_the_patterns_read_placeholders_as_globs():
    assert as_glob("results/suite/ENV[-MODEL]-cpu-sSEED.json") == "results/suite/**-cpu-s*.json"
    assert as_glob("results/speed/planning.json") == "results/speed/planning.json"
    assert fnmatch.fnmatch("results/suite/pusht-cpu-s11.json", "results/suite/*")
