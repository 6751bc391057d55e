"""Compare built-in scenarios' full default metrics with the golden record (issue 8: the redesign
must not change behaviour).

    python tests/golden/check_golden.py                 # run every recorded scenario, compare
    python tests/golden/check_golden.py pzt-force-limit panda-plane
    python tests/golden/check_golden.py --from-dir DIR  # compare DIR/<tag>/metrics.json instead
    python tests/golden/check_golden.py --record bilateral-1dof   # compare, then re-record

``--record`` is for the owner of the record only, after a deliberate change of behaviour: it
prints every difference (the changes to explain), then replaces the tags' metrics in the record.

Each entry of ``metrics.json`` here is ``tag -> {"argv": [...], "metrics": {...}}``; a float must
agree to 1e-9 relative (1e-300 absolute), also inside a list (element by element), every other
value (ints, booleans, strings, None) exactly. Exit status 1 when anything differs or is
missing. The full set takes several minutes
(bilateral-xy alone is the longest), so it is a CLI check, not a test; tests/test_golden.py runs
the quick ones in the suite.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).parent
RTOL = 1e-9


def load() -> dict:
    return json.loads((HERE / "metrics.json").read_text())


def differences(expected: dict, got: dict, path: str = "") -> list[str]:
    out: list[str] = []
    for key, want in expected.items():
        where = f"{path}{key}"
        if key not in got:
            out.append(f"{where}: missing")
            continue
        have = got[key]
        if isinstance(want, dict) and isinstance(have, dict):
            out += differences(want, have, where + ".")
        elif isinstance(want, list) and isinstance(have, list) and len(want) == len(have):
            # each element as a value of its own (a list of floats agrees to 1e-9 too)
            out += differences({str(i): w for i, w in enumerate(want)},
                               {str(i): h for i, h in enumerate(have)}, where + ".")
        elif isinstance(want, bool) or isinstance(have, bool) or want is None or have is None:
            if want is not have and want != have:
                out.append(f"{where}: {have!r} != {want!r}")
        elif isinstance(want, float) or isinstance(have, float):
            a, b = float(have), float(want)
            if math.isnan(a) and math.isnan(b):
                continue
            if not (abs(a - b) <= RTOL * max(abs(a), abs(b)) + 1e-300):
                out.append(f"{where}: {a!r} != {b!r} (rel {abs(a - b) / max(abs(b), 1e-300):.2e})")
        elif have != want:
            out.append(f"{where}: {have!r} != {want!r}")
    for key in got:
        if key not in expected:
            out.append(f"{path}{key}: not in the golden record")
    return out


def run(tag: str, argv: list[str], out: Path) -> dict:
    cmd = [sys.executable, "-m", "slidingmodes", "run", *argv, "--json", "--no-figures",
           "--quiet", "--out", str(out / tag)]
    res = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if res.returncode != 0:
        raise RuntimeError(f"{tag}: exit {res.returncode}: {res.stderr.strip()[-500:]}")
    return json.loads((out / tag / "metrics.json").read_text())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("tags", nargs="*")
    ap.add_argument("--from-dir", type=Path)
    ap.add_argument("--record", action="store_true",
                    help="after comparing, write the new metrics of the tags into the record")
    args = ap.parse_args()
    golden = load()
    tags = args.tags or list(golden)
    bad = 0
    with tempfile.TemporaryDirectory() as tmp:
        for tag in tags:
            entry = golden[tag]
            if args.from_dir:
                got = json.loads((args.from_dir / tag / "metrics.json").read_text())
            else:
                got = run(tag, entry["argv"], Path(tmp))
            diff = differences(entry["metrics"], got)
            print(f"{tag}: {'ok' if not diff else f'{len(diff)} differences'}")
            for d in diff if args.record else diff[:20]:
                print("   ", d)
            bad += bool(diff)
            if args.record:
                entry["metrics"] = got
                (HERE / "metrics.json").write_text(json.dumps(golden, indent=1) + "\n")
    return 0 if args.record else (1 if bad else 0)


if __name__ == "__main__":
    raise SystemExit(main())
