"""Run the Khronos glTF validator (npm gltf-validator, installed by `make test`)."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "tools" / "gltf_validate.js"


def validate(*paths) -> list[dict]:
    """Validator reports (``{"file", "issues": {numErrors, numWarnings, messages...}}``)."""
    node = shutil.which("node")
    assert node, "node is required for the glTF validator tests"
    assert (ROOT / "node_modules" / "gltf-validator").is_dir(), \
        "gltf-validator is missing: run `make validator` (npm ci)"
    out = subprocess.run([node, str(SCRIPT), *map(str, paths)], cwd=ROOT, capture_output=True,
                         text=True, timeout=300, check=True)
    return json.loads(out.stdout)


def problems(report: dict) -> list[str]:
    """Error and warning messages of one report (severity 0 and 1)."""
    return [f"{m['code']} at {m.get('pointer')}: {m['message']}"
            for m in report["issues"]["messages"] if m["severity"] <= 1]
