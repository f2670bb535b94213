"""Benchmark: reading a data folder cold (parsing) and from the parsed-data cache.

Usage: ``python analysis/bench_data.py [--data DIR] [--repeats N]``.

Every measurement runs in a fresh Python process, as a second tool run would: the time of
``load_dataset(DIR)`` inside that process (imports excluded), and the wall time of the whole
process (``python -c`` with the import of ``mothfit.data``). Measured for the published
``.mat`` files and for the same data converted to tables (csv, and parquet when pyarrow is
installed), each

* cold: ``MOTHFIT_CACHE=off``, the files parsed;
* first run: an empty cache folder, parsed and the entry written;
* from the cache: the entry read (the content hash of the files checked first).

Writes the section ``data`` of docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _benchdoc import machine, update_section  # noqa: E402

from mothfit.data.dataset import convert, real_data_dir

_CODE = """import json, time
t0 = time.perf_counter()
from mothfit.data import load_dataset, load_raw
t1 = time.perf_counter()
ds = load_dataset({data!r})
t2 = time.perf_counter()
print(json.dumps({{"load": t2 - t1, "import": t1 - t0, "from_cache": load_raw({data!r}).from_cache,
                  "fingerprint": ds.fingerprint, "rows": ds.n_raw, "dropped": ds.n_dropped}}))
"""


def run_once(data: Path, cache: str) -> dict:
    env = {**os.environ, "MOTHFIT_CACHE": cache}
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", _CODE.format(data=str(data))], capture_output=True, text=True,
                         env=env, check=True).stdout
    doc = json.loads(out.strip().splitlines()[-1])
    doc["process"] = time.perf_counter() - t0
    return doc


def measure(data: Path, repeats: int, tmp: Path) -> dict:
    cold = [run_once(data, "off") for _ in range(repeats)]
    cache = tmp / f"cache-{data.name}"
    first = run_once(data, str(cache))
    warm = [run_once(data, str(cache)) for _ in range(repeats)]
    assert not any(r["from_cache"] for r in cold + [first]) and all(r["from_cache"] for r in warm)
    assert len({r["fingerprint"] for r in cold + [first] + warm}) == 1
    best = lambda rs, k: min(r[k] for r in rs)  # noqa: E731
    return {"cold": best(cold, "load"), "cold_process": best(cold, "process"), "first": first["load"],
            "warm": best(warm, "load"), "warm_max": max(r["load"] for r in warm),
            "warm_process": best(warm, "process"), "fingerprint": first["fingerprint"], "rows": first["rows"],
            "dropped": first["dropped"], "entry_mb": sum(p.stat().st_size for p in cache.glob("*.npz")) / 1e6}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=real_data_dir())
    ap.add_argument("--repeats", type=int, default=3, help="processes per measurement (the best is kept)")
    args = ap.parse_args(argv)
    load0 = os.getloadavg()[0]
    results = {}
    with tempfile.TemporaryDirectory(prefix="bench-data-") as tmp:
        tmp = Path(tmp)
        folders = {".mat files": args.data}
        formats = ["csv"] + (["parquet"] if importlib.util.find_spec("pyarrow") else [])
        for fmt in formats:
            os.environ["MOTHFIT_CACHE"] = "off"
            convert(args.data, tmp / f"tables-{fmt}", fmt)
            folders[f"tables ({fmt})"] = tmp / f"tables-{fmt}"
        for name, folder in folders.items():
            results[name] = r = measure(folder, args.repeats, tmp)
            print(f"{name}: cold {r['cold']:.2f} s, first {r['first']:.2f} s, from the cache {r['warm']:.3f} s "
                  f"(process {r['warm_process']:.2f} s), fingerprint {r['fingerprint']}", flush=True)
    rows = "\n".join(
        f"| {name} | {r['cold']:.2f} s | {r['first']:.2f} s | {r['warm']:.3f} s (worst {r['warm_max']:.3f} s) | "
        f"{r['cold_process']:.1f} s / {r['warm_process']:.1f} s | {r['entry_mb']:.1f} MB | `{r['fingerprint']}` |"
        for name, r in results.items())
    first = next(iter(results.values()))
    body = f"""## data: reading a data folder, cold and from the parsed-data cache (`analysis/bench_data.py`)

Machine: {machine()}; load average {load0:.1f} at the start, {os.getloadavg()[0]:.1f} at the end
(other jobs share the cores: times are upper bounds). Data: `{args.data}` ({first['rows']:,} rows,
{first['dropped']} dropped for a NaN), and the same converted by `python -m mothfit.data convert`.
Each time is `load_dataset` inside a fresh process (imports excluded; best of {args.repeats}
processes); "process" is the wall time of the whole `python -c` run, interpreter start and
imports included. Cold: `MOTHFIT_CACHE=off`; first run: empty cache folder (parse and write
the entry); from the cache: a later process (the files' content hash checked, the entry read
and its checksum verified).

| folder | cold | first run | from the cache | process, cold / cached | cache entry | fingerprint |
| --- | ---: | ---: | ---: | ---: | ---: | --- |
{rows}

Goal: a second process loads the published files in well under a second.
"""
    update_section("data", body)
    print(body)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
