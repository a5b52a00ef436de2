"""Analysis at the speed of the runs (issue 25): what is drawn (--figures), runs analysed in worker
processes (-j), the per-run cache beside the run file, figures drawn again from the files, and the
cheaper figures drawing the same pictures as before, pixel for pixel.

Every comparison of outputs here is exact (bytes of the tables, pixels of the PNGs): the cache stores
floats exactly (repr in JSON, raw bytes in npz), the workers compute what this process computes, and
the faster drawing draws the same paths in the same order; nothing was meant to change. The only
entry of summary.json allowed to differ between two analyses is ``output``, the directory written to.
"""

from __future__ import annotations

import io
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, simshear

from simshear.analysis import cache, per_run, report
from simshear.errors import RunFileError

SEEDS = (3, 4, 5)
NONE = "none"  # the tests of the cache draw nothing: drawing is tested below


@pytest.fixture(scope="module")
def seeds(tmp_path_factory) -> dict:
    """Three realisations of configs/tiny.yaml (seeds 3, 4, 5) and, as "mu", seed 3 at another friction
    (another setting), made once; tests copy them."""
    d = tmp_path_factory.mktemp("seeds")
    out = {}
    for s, sets in [(s, [f"seed={s}"]) for s in SEEDS] + [("mu", ["seed=3", "shear.friction=0.3"])]:
        out[s] = d / f"s{s}.h5"
        res = simshear(
            "run",
            ROOT / "configs/tiny.yaml",
            "-o",
            out[s],
            "--quiet",
            *(x for v in sets for x in ("--set", v)),
        )
        assert res.returncode == 0, res.stderr
    return out


def _copies(seeds, d: Path, which=SEEDS) -> list[Path]:
    d.mkdir(parents=True, exist_ok=True)
    return [Path(shutil.copy(seeds[s], d / f"s{s}.h5")) for s in which]


def _files(d: Path) -> dict[str, bytes]:
    """Every file under ``d`` (relative name -> bytes), summary.json files without their ``output``."""
    out = {}
    for p in sorted(d.rglob("*")):
        if p.is_file():
            data = p.read_bytes()
            if p.name == "summary.json":
                doc = json.loads(data)
                doc.pop("output", None)
                for s in doc.get("runs", {}).values():
                    s.pop("output", None)
                data = json.dumps(doc).encode()
            out[str(p.relative_to(d))] = data
    return out


def _pixels(path: Path) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(path))


def _same_outputs(a: Path, b: Path) -> None:
    fa, fb = _files(a), _files(b)
    assert sorted(fa) == sorted(fb)
    differ = [k for k in fa if fa[k] != fb[k]]
    assert not differ, differ


class Counter:
    """Counts the runs whose numbers are computed (calls of per_run.analyze_run) in this process."""

    def __init__(self, monkeypatch):
        self.paths: list[Path] = []
        real = per_run.analyze_run

        def counting(path, *args, **kwargs):
            self.paths.append(Path(path))
            return real(path, *args, **kwargs)

        monkeypatch.setattr(per_run, "analyze_run", counting)


# ---------------------------------------------------------------------------------------------
# The cache


def test_adding_runs_analyses_only_the_new_ones(seeds, tmp_path, monkeypatch):
    runs = _copies(seeds, tmp_path / "runs")
    count = Counter(monkeypatch)
    first = report.analyze_runs(runs[:2], tmp_path / "a1", figures=NONE)
    assert count.paths == runs[:2] and first.computed == runs[:2] and not first.cached
    second = report.analyze_runs(runs, tmp_path / "a2", figures=NONE)  # a third realisation added
    assert count.paths == runs  # only the new run was analysed
    assert second.computed == runs[2:] and second.cached == runs[:2]
    assert any("numbers of 2 of 3 runs read from the cache" in line for line in second.lines())
    # what the cache gave is what computing gives, file for file and byte for byte
    fresh = report.analyze_runs(runs, tmp_path / "a3", cache=False, figures=NONE)
    assert fresh.computed == runs and count.paths == runs + runs
    _same_outputs(tmp_path / "a2", tmp_path / "a3")
    assert not list((tmp_path / "runs").glob("*.tmp-*"))  # no temporary file left behind


def test_a_cached_analysis_names_the_run_as_given(seeds, tmp_path, monkeypatch):
    (run,) = _copies(seeds, tmp_path / "runs", (3,))
    report.analyze_runs([run], tmp_path / "a", figures=NONE)
    monkeypatch.chdir(tmp_path)
    res = report.analyze_runs([Path("runs/s3.h5")], tmp_path / "b", figures=NONE)
    assert res.cached == [Path("runs/s3.h5")]
    assert json.loads((tmp_path / "b" / "summary.json").read_text())["file"] == "runs/s3.h5"


@pytest.mark.parametrize("damage", ["truncated", "bytes", "numbers", "header", "incomplete"])
def test_a_damaged_entry_is_never_trusted(seeds, tmp_path, monkeypatch, damage):
    (run,) = _copies(seeds, tmp_path / "runs", (4,))
    report.analyze_runs([run], tmp_path / "ref", figures=NONE)
    (entry,) = (tmp_path / "runs").glob("s4.h5.analysis-*.npz")
    data = entry.read_bytes()
    if damage == "truncated":
        entry.write_bytes(data[: len(data) // 2])
    elif damage == "bytes":
        entry.write_bytes(data[:1000] + bytes(b ^ 0xFF for b in data[1000:1100]) + data[1100:])
    elif damage == "incomplete":  # a whole entry of the right key that does not hold a run's numbers
        with np.load(entry) as z:
            key = cache.CacheKey(**json.loads(bytes(z["header"]))["key"])
        cache.store(entry, key, {"frames": []})
    else:  # a well-formed entry whose numbers (or key) were changed without its digest
        with np.load(entry) as z:
            members = {k: z[k] for k in z.files}
        if damage == "numbers":
            a = next(
                k for k in members if k.startswith("a") and members[k].dtype == float and members[k].size
            )
            members[a] = members[a] + 1.0
        else:
            head = json.loads(bytes(members["header"]))
            head["key"]["run_sha256"] = cache.file_digest(seeds[3])  # claims to be another run's
            members["header"] = np.frombuffer(json.dumps(head).encode(), np.uint8)
        with entry.open("wb") as fh:
            np.savez(fh, **members)
    count = Counter(monkeypatch)
    res = report.analyze_runs([run], tmp_path / "again", figures=NONE)
    assert count.paths == [run] and res.computed == [run]  # analysed again
    if damage != "header":  # a key that does not match is stale, not damaged: no note
        assert any("cache entry" in n and "damaged" in n for n in res.cache_notes), res.cache_notes
    _same_outputs(tmp_path / "ref", tmp_path / "again")
    # and the entry was replaced by a good one
    count.paths.clear()
    assert report.analyze_runs([run], tmp_path / "third", figures=NONE).cached == [run] and not count.paths


def test_a_stale_entry_is_never_trusted(seeds, tmp_path, monkeypatch):
    import h5py

    (run,) = _copies(seeds, tmp_path / "runs", (5,))
    report.analyze_runs([run], tmp_path / "a", figures=NONE)
    count = Counter(monkeypatch)
    report.analyze_runs([run], tmp_path / "b", bins=15, figures=NONE)  # other options: another entry
    assert count.paths == [run] and len(list((tmp_path / "runs").glob("s5.h5.analysis-*.npz"))) == 2
    with h5py.File(run, "r+") as f:  # the run file changes (e.g. resumed): its digest with it
        f["simshear/status"].attrs["message"] = "touched"
    count.paths.clear()
    assert report.analyze_runs([run], tmp_path / "c", figures=NONE).computed == [run] and count.paths == [run]
    # the code is part of the key: an entry of another analysis code is stale
    monkeypatch.setattr(cache, "code_digest", lambda: "another-version")
    count.paths.clear()
    assert report.analyze_runs([run], tmp_path / "d", figures=NONE).computed == [run] and count.paths == [run]


def test_entries_are_written_whole_or_not_at_all(seeds, tmp_path, monkeypatch):
    (run,) = _copies(seeds, tmp_path / "runs", (3,))
    report.analyze_runs([run], tmp_path / "a", figures=NONE)
    (entry,) = (tmp_path / "runs").glob("*.npz")
    before = entry.read_bytes()

    def full_disk(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(cache.os, "fsync", full_disk)  # the write fails after the bytes went out
    numbers = per_run.analyze_run(run, frames=True).numbers()
    key = cache.cache_key(run, (0.0, 0.04), 10.0, "circle", "binned")
    with pytest.raises(OSError):
        cache.store(entry, key, numbers)
    assert entry.read_bytes() == before and not list((tmp_path / "runs").glob("*.tmp-*"))
    # an analysis whose numbers cannot be cached still succeeds, and says so (only the cache's store
    # fails now: the outputs, written whole, fsync too)
    monkeypatch.undo()
    monkeypatch.setattr(cache, "store", full_disk)
    (tmp_path / "runs" / entry.name).unlink()
    res = report.analyze_runs([run], tmp_path / "b", figures=NONE)
    assert res.computed == [run] and any("not cached" in n for n in res.cache_notes)
    assert (tmp_path / "b" / "summary.json").exists() and not list((tmp_path / "runs").glob("*.npz"))


def test_no_cache_neither_reads_nor_writes(seeds, tmp_path, monkeypatch):
    (run,) = _copies(seeds, tmp_path / "runs", (4,))
    count = Counter(monkeypatch)
    report.analyze_runs([run], tmp_path / "a", cache=False, figures=NONE)
    report.analyze_runs([run], tmp_path / "b", cache=False, figures=NONE)
    assert count.paths == [run, run] and not list((tmp_path / "runs").glob("*.npz"))


def test_the_codec_refuses_what_it_cannot_restore(tmp_path):
    key = cache.CacheKey("p", "0" * 64, {}, "c")
    with pytest.raises(cache.CacheError):
        cache.store(tmp_path / "e.npz", key, {"x": object()})
    with pytest.raises(cache.CacheError):
        cache.store(tmp_path / "e.npz", key, {"x": np.array([None, 1], dtype=object)})
    tree = {
        "t": (1, 2.5, "s"),
        "n": np.float32(0.1),
        "d": {3: "int key"},
        "a": np.arange(3),
        "nan": float("nan"),
    }
    cache.store(tmp_path / "e.npz", key, tree)
    got, why = cache.load(tmp_path / "e.npz", key)
    assert why == "" and got["t"] == (1, 2.5, "s") and got["d"] == {3: "int key"}
    assert type(got["n"]) is np.float32 and got["n"] == np.float32(0.1) and np.isnan(got["nan"])
    assert got["a"].tolist() == [0, 1, 2]


# ---------------------------------------------------------------------------------------------
# What is drawn


def _pngs(d: Path) -> set[str]:
    return {str(p.relative_to(d)) for p in d.rglob("*.png")}


def test_what_is_drawn(seeds, tmp_path):
    runs = _copies(seeds, tmp_path / "runs", (3, 4))
    auto = report.analyze_runs(runs, tmp_path / "auto")  # realisations: the ensemble's figures only
    assert auto.figures == "ensemble" and auto.ensembles
    assert (
        _pngs(tmp_path / "auto") == {f"ensemble/{p}" for p in _pngs(tmp_path / "auto" / "ensemble")} != set()
    )
    for lab in ("tiny", "tiny-2"):  # but every run's tables and summary
        assert {p.name for p in (tmp_path / "auto" / lab).iterdir()} == {
            "series.csv", "fabric_frames.csv", "roses.json", "summary.json"
        }  # fmt: skip
    report.analyze_runs(runs, tmp_path / "none", figures="none")
    assert not _pngs(tmp_path / "none")
    assert _files(tmp_path / "none") == {k: v for k, v in _files(tmp_path / "auto").items() if k.endswith(
        (".csv", ".json", ".md"))}  # fmt: skip
    report.analyze_runs(runs, tmp_path / "all", figures="all")
    drawn = _pngs(tmp_path / "all")
    assert {
        "fig04_stress_strain.png",
        "tiny/fig07_rose_normals.png",
        "tiny-2/fig05_principal_directions.png",
    } <= drawn
    assert _pngs(tmp_path / "auto") < drawn
    with pytest.raises(Exception, match="--figures"):
        report.analyze_runs(runs[:1], tmp_path / "bad", figures="some")


def test_several_settings_get_every_figure_by_default(seeds, tmp_path):
    runs = _copies(seeds, tmp_path / "runs", (3, "mu"))  # two settings: not realisations of one
    res = report.analyze_runs(runs, tmp_path / "o", parts=("series",))
    assert not res.ensembles and res.figures == "all"
    assert _pngs(tmp_path / "o") == {
        "fig04_stress_strain.png", "tiny/fig05_principal_directions.png", "tiny-2/fig05_principal_directions.png"
    }  # fmt: skip


# ---------------------------------------------------------------------------------------------
# Worker processes


@pytest.mark.slow
def test_two_workers_write_the_same_files_as_one(seeds, tmp_path):
    runs = _copies(seeds, tmp_path / "runs", (3, 4))
    kw = dict(figures="all", cache=False, parts=("series", "fabric"))  # roses and specimen pictures too
    report.analyze_runs(runs, tmp_path / "j1", **kw)
    res = report.analyze_runs(runs, tmp_path / "j2", jobs=2, **kw)
    assert res.computed == runs
    _same_outputs(tmp_path / "j1", tmp_path / "j2")
    assert not [p for p in (tmp_path / "j2").iterdir() if p.name.startswith(".staging")]


def test_a_worker_reports_a_damaged_run_as_the_serial_analysis_does(seeds, tmp_path):
    runs = _copies(seeds, tmp_path / "runs", (3, 4))
    runs[1].write_bytes(runs[1].read_bytes()[:5000])
    for jobs in (1, 2):
        with pytest.raises(RunFileError, match="s4.h5"):
            report.analyze_runs(runs, tmp_path / f"j{jobs}", jobs=jobs)
        assert not [p for p in (tmp_path / f"j{jobs}").iterdir() if p.name.startswith(".staging")]


def test_the_command_line_takes_jobs_figures_and_no_cache(seeds, tmp_path):
    runs = _copies(seeds, tmp_path / "runs", (3, 4))
    r = simshear("analyze", *runs, "-o", tmp_path / "o", "-j", "2", "--figures", "none", "--no-cache")
    assert r.returncode == 0, r.stderr
    assert "figures: none" in r.stdout and not _pngs(tmp_path / "o")
    assert not list((tmp_path / "runs").glob("*.npz"))
    r = simshear("analyze", runs[0], "-j", "0")
    assert r.returncode == 2 and "-j 0" in r.stderr and "Traceback" not in r.stderr


# ---------------------------------------------------------------------------------------------
# Figures drawn later, from the files


@pytest.mark.slow
def test_figures_drawn_later_are_those_of_the_analysis(seeds, tmp_path, monkeypatch):
    runs = _copies(seeds, tmp_path / "runs", (3, 4))
    report.analyze_runs(runs[:1], tmp_path / "drawn")  # one run: every figure, drawn with its numbers
    report.analyze_runs(runs, tmp_path / "later")  # realisations: no run's figures
    count = Counter(monkeypatch)
    from simshear.cli import main

    assert main(["figures", str(tmp_path / "later" / "tiny")]) == 0
    assert not count.paths  # nothing recomputed
    drawn = _pngs(tmp_path / "drawn")
    assert drawn and drawn == _pngs(tmp_path / "later" / "tiny")
    for name in sorted(drawn):
        a, b = _pixels(tmp_path / "drawn" / name), _pixels(tmp_path / "later" / "tiny" / name)
        assert a.shape == b.shape and np.array_equal(a, b), name
    # a directory of several runs: each run's figures; without the run file, all but the specimen
    runs[1].unlink()
    from simshear.analysis.redraw import redraw

    res = redraw(tmp_path / "later")
    assert any("no specimen pictures" in n for n in res.notes)
    assert "fig07_rose_normals.png" in _pngs(tmp_path / "later" / "tiny-2")
    assert not list((tmp_path / "later" / "tiny-2").glob("specimen_*"))
    with pytest.raises(RunFileError, match="series.csv"):
        redraw(tmp_path / "runs")


def test_roses_json_holds_the_rose_diagrams_exactly(seeds):
    from simshear.analysis.roses import read_roses_json, write_roses_json

    ra = per_run.analyze_run(seeds[3])
    back = read_roses_json(write_roses_json(ra.rose_fabrics, seeds[3].parent / "roses.json"))
    assert len(back) == len(ra.rose_fabrics) > 0
    for (r0, k0, g0, f0), (r1, k1, g1, f1) in zip(ra.rose_fabrics, back, strict=True):
        assert (r0, k0, g0) == (r1, k1, g1)
        for name in ("centres", "E", "fn_mean", "ft_mean", "counts"):
            np.testing.assert_array_equal(getattr(f0, name), getattr(f1, name))
        assert f0.binned == f1.binned or all(
            a == b or (np.isnan(a) and np.isnan(b))
            for a, b in zip(vars(f0.binned).values(), vars(f1.binned).values(), strict=True)
            if not isinstance(a, str)
        )


# ---------------------------------------------------------------------------------------------
# Cheaper figures, the same pictures


def _png(fig, **kwargs) -> np.ndarray:
    from PIL import Image

    b = io.BytesIO()
    fig.savefig(b, format="png", dpi=100, **kwargs)
    return np.asarray(Image.open(io.BytesIO(b.getvalue())))


def _bar_roses(ax, centres, heights, width, label, fill=True):
    """The rose bars as they were drawn before (one Rectangle per bin through Axes.bar)."""
    style = {"color": "0.8"} if fill else {"fill": False}
    return ax.bar(centres, heights, width=width, edgecolor="0.3", lw=0.5, label=label, **style)


def test_every_figure_is_the_picture_savefig_tight_draws(seeds):
    """figures.save crops a PNG to figures.tight_bbox (no extra draw); savefig(bbox_inches="tight") is the
    reference. Every kind of figure of the analysis: one run's, overlaid, an ensemble's."""
    from simshear.analysis import figures as F
    from simshear.analysis import run_figures as RF

    ras = [per_run.analyze_run(seeds[s]) for s in SEEDS]
    ens, _ = report.realisation_ensembles(ras)
    figs = [draw(ras[0]) for draw in RF._PER_RUN.values()] + [RF.fig04_stress_strain(ras[:1], False)]
    figs += [RF.fig04_stress_strain(ras, True)] + [draw(ras) for draw in RF._OVERLAID.values()]
    figs += [draw(ens[0][1]) for group in RF._ENSEMBLE.values() for _, draw in group]
    figs = [f for f in figs if f is not None]
    assert len(figs) >= 20
    for fig in figs:
        fast = _png(fig, bbox_inches=F.tight_bbox(fig, 100))
        ref = _png(fig, bbox_inches="tight")
        assert fast.shape == ref.shape and np.array_equal(fast, ref)


def test_rose_bars_are_the_pictures_axes_bar_draws(seeds, monkeypatch):
    from simshear.analysis import figures as F
    from simshear.analysis import run_figures as RF

    ra = per_run.analyze_run(seeds[4])
    stems = ("fig07_rose_normals", "fig08_rose_normal_forces", "fig09_rose_tangential_forces")
    new = [_png(RF._PER_RUN[s](ra), bbox_inches="tight") for s in stems]
    monkeypatch.setattr(F, "_rose_bars", _bar_roses)
    old = [_png(RF._PER_RUN[s](ra), bbox_inches="tight") for s in stems]
    for s, a, b in zip(stems, new, old, strict=True):
        assert a.shape == b.shape and np.array_equal(a, b), s


def test_vector_figures_are_reproducible(seeds, tmp_path):
    from simshear.analysis import run_figures as RF

    ra = per_run.analyze_run(seeds[5])
    for k in (1, 2):
        RF._save(RF._PER_RUN["fig10_anisotropy"](ra), tmp_path / str(k) / "f", ("pdf", "svg"))
    for fmt in ("pdf", "svg"):
        assert (tmp_path / "1" / f"f.{fmt}").read_bytes() == (tmp_path / "2" / f"f.{fmt}").read_bytes()
