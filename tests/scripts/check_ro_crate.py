"""Validates results folders' RO-Crates (tests/results/metadata.rs runs it in a throwaway venv).

For each folder: ro-crate-py loads the crate; the Workflow Run Crate profile's
structure is checked (the campaign file as the main workflow, a CreateAction using
it, every file's SHA-256); and rocrate-validator checks the workflow-run-crate-0.5
profile's REQUIRED level. The validator resolves the crate's @context
(https://w3id.org/ro/crate/1.1/context) over the network; where w3id.org cannot be
reached, it validates a copy whose @context is ro-crate-py's bundled RO-Crate 1.1
context, with bioschemas terms under https://bioschemas.org/ as the published
context has them (the bundled copy keeps an older /terms/ path).
"""
import hashlib
import json
import shutil
import subprocess
import sys
import tempfile
import urllib.request
from pathlib import Path

from rocrate.rocrate import ROCrate
import rocrate


def structure(folder: Path) -> None:
    crate = ROCrate(str(folder))
    main = crate.mainEntity
    assert main is not None, "no mainEntity"
    for t in ("File", "SoftwareSourceCode", "ComputationalWorkflow"):
        assert t in main.type, f"mainEntity {main.id} is not a {t}"
    assert main.id.startswith("campaigns/"), main.id
    runs = [e for e in crate.get_entities() if e.type == "CreateAction"]
    assert len(runs) == 1, f"{len(runs)} CreateActions"
    run = runs[0]
    assert run["instrument"].id == main.id
    assert run.get("startTime") and run.get("endTime"), "the run has no start or end"
    results = run["result"]
    assert any(r.id == "report.json" for r in results), "report.json is not an output"
    files = [e for e in crate.get_entities() if "File" in (e.type if isinstance(e.type, list) else [e.type])]
    hashed = 0
    for f in files:
        sha = f.get("sha256")
        if sha is None:
            continue
        got = hashlib.sha256((folder / f.id).read_bytes()).hexdigest()
        assert got == sha, f"{f.id}: sha256 {got}, the crate says {sha}"
        hashed += 1
    assert hashed >= 3, f"only {hashed} files hashed"
    print(f"{folder}: structure ok ({hashed} files hashed)")


def w3id_reachable() -> bool:
    try:
        urllib.request.urlopen("https://w3id.org/ro/crate/1.1/context", timeout=10)
        return True
    except Exception:
        return False


def profile(folder: Path, online: bool) -> None:
    target = folder
    scratch = None
    if not online:
        scratch = Path(tempfile.mkdtemp())
        target = scratch / folder.name
        shutil.copytree(folder, target)
        bundled = Path(rocrate.__file__).parent / "data" / "ro-crate.jsonld"
        context = json.loads(bundled.read_text())["@context"]
        for k, v in list(context.items()):
            if isinstance(v, str) and v.startswith("https://bioschemas.org/terms/"):
                context[k] = v.replace("https://bioschemas.org/terms/", "https://bioschemas.org/")
        meta = target / "ro-crate-metadata.json"
        doc = json.loads(meta.read_text())
        doc["@context"] = context
        meta.write_text(json.dumps(doc))
    validator = Path(sys.executable).parent / "rocrate-validator"
    out = subprocess.run(
        [str(validator), "validate", "-p", "workflow-run-crate-0.5", "--no-paging", "-f", "json", str(target)],
        capture_output=True, text=True, timeout=600,
    )
    text = out.stdout + out.stderr
    report = json.loads(text[text.index("{"):])
    if scratch:
        shutil.rmtree(scratch)
    issues = [f"{i['check']['identifier']}: {i['message']}" for i in report.get("issues", [])]
    assert report.get("passed"), f"{folder}: " + "; ".join(issues)
    print(f"{folder}: workflow-run-crate-0.5 REQUIRED ok ({'online' if online else 'bundled'} context)")


if __name__ == "__main__":
    online = w3id_reachable()
    for arg in sys.argv[1:]:
        folder = Path(arg)
        structure(folder)
        profile(folder, online)
