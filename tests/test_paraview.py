"""ParaView's view of a run: the .vtu, .vti and .pvd files read back by independent readers.

meshio reads the particles (.vtu), VTK reads the grid (.vti) and every file a collection lists; what
they find must equal what the run's own .npz snapshots hold. The VTK wheel has no .pvd reader
(vtkPVDReader and vtkXMLCollectionReader live in ParaView, not VTK), so each collection is parsed
with xml.etree and every dataset it names is opened with VTK's generic XML reader, relative to the
.pvd as ParaView resolves it: one file opens the whole run. Runs write into pytest's tmp_path.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path

import meshio
import numpy as np
import pytest
from vtkmodules.util.numpy_support import vtk_to_numpy
from vtkmodules.vtkIOXML import vtkXMLGenericDataObjectReader, vtkXMLImageDataReader

import sph
import sph.driver.run
from sph.core.state import State
from sph.driver.checkpoint import load_checkpoint

ROOT = Path(__file__).resolve().parent.parent
FORMATS = '["npz", "vtu", "vti"]'
# a small dam break in 2-D (moving fluid: 200 fluid particles, ~190 steps) and a coarse column in 3-D
CASES = {
    "dam_break_2d": ("scenes/dam_break_2d.toml", {"discretisation.dx": "0.1", "scene.t_end": "0.05",
                                                  "output.every": "0.01", "output.grid.spacing": "0.2"}),
    "hydrostatic_3d": ("scenes/hydrostatic_3d.toml", {"discretisation.dx": "0.1", "scene.t_end": "0.02",
                                                      "output.every": "0.005", "output.grid.spacing": "0.2"}),
}
# the column at a fixed dt (1 ms, below the 1.08 ms bound at dx = 0.1), outputs every 10 steps,
# a checkpoint every 15: the resume cases are bit for bit (the fixed dt lands outputs on steps)
COLUMN = ("scenes/hydrostatic_2d.toml", {"discretisation.dx": "0.1", "scene.t_end": "0.05", "time.dt": "0.001",
                                         "output.every": "0.01", "output.grid.spacing": "0.2",
                                         "output.checkpoint_every": "15"})


def run(case: tuple[str, dict[str, str]], out: Path, **changes: str) -> sph.RunResult:
    """The case's scene, with vtu and vti output and any further overrides, run on the fast engine."""
    path, overrides = case
    scene = sph.load_scene(ROOT / path, {**overrides, "output.formats": FORMATS, **changes})
    return sph.simulate(scene, engine="fast", out=out, progress=False)


def read_pvd(path: Path) -> list[tuple[float, str]]:
    """(timestep, file) of every DataSet of a ParaView collection, checking its structure."""
    root = ET.parse(path).getroot()
    assert root.tag == "VTKFile" and root.get("type") == "Collection"
    [collection] = list(root)
    assert collection.tag == "Collection"
    entries = []
    for item in collection:
        assert item.tag == "DataSet" and item.get("part") == "0", ET.tostring(item)
        entries.append((float(item.get("timestep")), item.get("file")))
    return entries


def npz(folder: Path, name: str) -> dict[str, np.ndarray]:
    with np.load(folder / "snapshots" / name) as data:
        return {key: data[key] for key in data.files}


def vtk_open(path: Path):
    """The data object of any VTK XML file, through VTK's own reader (fails on a missing file)."""
    assert path.is_file(), path
    reader = vtkXMLGenericDataObjectReader()
    reader.SetFileName(str(path))
    reader.Update()
    return reader.GetOutputDataObject(0)


def read_vti(path: Path):
    """(the image, its point coordinates (M, 3) in VTK's own order, its point arrays {name: array})."""
    reader = vtkXMLImageDataReader()
    reader.SetFileName(str(path))
    reader.Update()
    image = reader.GetOutput()
    points = np.array([image.GetPoint(i) for i in range(image.GetNumberOfPoints())])
    data = image.GetPointData()
    arrays = {data.GetArrayName(i): vtk_to_numpy(data.GetArray(i)) for i in range(data.GetNumberOfArrays())}
    return image, points, arrays


def padded(values: np.ndarray) -> np.ndarray:
    """(N, d) vectors as VTK stores them, (N, 3) with zeros beyond d."""
    return np.pad(values, ((0, 0), (0, 3 - values.shape[1])))


@pytest.fixture(scope="module", autouse=True)
def no_report_figures():
    """Runs here skip report.md and its matplotlib figures (about 2 s a run, read by no test here;
    tests/test_cli.py checks them); the snapshots, collections and checkpoints are written as ever."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(sph.driver.run, "write_run_report", lambda result: None)
        yield


@pytest.fixture(scope="module", params=sorted(CASES))
def finished(request, tmp_path_factory) -> sph.RunResult:
    return run(CASES[request.param], tmp_path_factory.mktemp(request.param))


@pytest.fixture(scope="module")
def unbroken(tmp_path_factory) -> sph.RunResult:
    """The column run straight through to 0.05 s, against which the resumed runs are held."""
    return run(COLUMN, tmp_path_factory.mktemp("unbroken"))


def test_meshio_reads_every_vtu_as_the_npz_snapshot(finished) -> None:
    """Exact equality: pyevtk writes the float64 arrays as raw binary and meshio decodes the same
    bytes, so no digit may change (id and the wall flag are stored as floats, exact below 2^53)."""
    folder = finished.folder
    vtus = sorted((folder / "snapshots").glob("*.vtu"))
    assert [p.stem for p in vtus] == [p.stem for p in sorted((folder / "snapshots").glob("[0-9]*.npz"))]
    assert len(vtus) == len(finished.records) >= 5
    for path in vtus:
        mesh = meshio.read(path)
        snap = npz(folder, path.stem + ".npz")
        n = len(snap["id"])
        assert [(block.type, len(block.data)) for block in mesh.cells] == [("vertex", n)]
        np.testing.assert_array_equal(mesh.points, padded(snap["x"]), err_msg=path.name)
        data = {key: np.squeeze(values) for key, values in mesh.point_data.items()}
        assert set(data) == {"velocity", "density", "pressure", "id", "is_wall"}
        np.testing.assert_array_equal(data["velocity"], padded(snap["v"]), err_msg=path.name)
        for key, name in (("density", "rho"), ("pressure", "p"), ("id", "id"), ("is_wall", "is_wall")):
            np.testing.assert_array_equal(data[key], snap[name].astype(float), err_msg=f"{path.name}: {key}")
    assert np.abs(snap["v"]).max() > 0 and np.ptp(snap["p"]) > 0  # the last output moves and varies


def test_vtk_reads_every_vti_as_the_interpolation_of_the_npz_state(finished) -> None:
    """The .npz holds the particles, not the grid: the grid fields are recomputed by the fast engine's
    interpolation from the .npz state at the points VTK reports (its own origin, spacing and order).
    Tolerance rtol 1e-12: the .npz is ordered by id, the run's state by the engine's cells, so the
    kernel sums run in another order, round-off only (about 1e-16 per term)."""
    scene, folder = finished.scene, finished.folder
    d = scene.dim
    engine = sph.make_engine("fast", scene)
    vtis = sorted((folder / "snapshots").glob("grid_*.vti"))
    assert len(vtis) == len(finished.records)
    for k, path in enumerate(vtis):
        image, points, arrays = read_vti(path)
        assert image.GetOrigin()[:d] == pytest.approx(scene.domain.lower, abs=1e-12)
        assert image.GetSpacing() == pytest.approx((scene.output.grid.spacing,) * 3)
        assert np.all(points[:, d:] == 0.0) and len(points) == np.prod(image.GetDimensions()) > 50
        snap = npz(folder, f"{k:05d}.npz")
        carried = snap["rho"] if scene.discretisation.density == "continuity" else None  # rho is state then
        state = State(x=snap["x"], v=snap["v"], m=snap["m"], is_wall=snap["is_wall"], id=snap["id"],
                      t=float(snap["t"]), step=int(snap["step"]), rho=carried)
        expected = engine.interpolate(state, np.ascontiguousarray(points[:, :d]), scene.output.grid.shepard)
        expected["velocity"] = padded(expected["velocity"])
        assert set(arrays) == set(expected)
        for name, values in expected.items():
            scale = np.abs(values).max()
            np.testing.assert_allclose(arrays[name], values, rtol=1e-12, atol=1e-12 * scale,
                                       err_msg=f"{path.name}: {name}")
    assert np.ptp(arrays["pressure"]) > 0 and np.abs(arrays["velocity"]).max() > 0  # not a uniform field


@pytest.mark.parametrize("collection, pattern, kind", [("particles.pvd", "[0-9]*.vtu", "vtkUnstructuredGrid"),
                                                       ("grid.pvd", "grid_*.vti", "vtkImageData")])
def test_each_pvd_lists_every_output_with_its_simulated_time(finished, collection, pattern, kind) -> None:
    """Every file of the series, in order, with the .npz's time to the last bit (written with repr),
    and every file opens through the collection's relative path."""
    pvd = finished.folder / "snapshots" / collection
    entries = read_pvd(pvd)
    assert [name for _, name in entries] == sorted(p.name for p in pvd.parent.glob(pattern))
    times = [t for t, _ in entries]
    assert times == [float(npz(finished.folder, f"{k:05d}.npz")["t"]) for k in range(len(entries))]
    assert times == [r["t"] for r in finished.records] and times == sorted(set(times))
    n = finished.state.n if kind == "vtkUnstructuredGrid" else None
    for _, name in entries:
        data = vtk_open(pvd.parent / name)
        assert data.GetClassName() == kind and data.GetNumberOfPoints() == (n or data.GetNumberOfPoints()) > 0
    assert not list(finished.folder.rglob(".*"))  # written to temporary names and renamed: no leftovers


def crash_after(monkeypatch, step: int) -> None:
    """Make the run stop hard right after ``step`` (a power cut: no checkpoint on the way out)."""
    original = sph.driver.run.Run.take_step

    def take_step(self, dt, t_end):
        original(self, dt, t_end)
        if self.state.step == step:
            raise SystemExit("simulated crash")

    monkeypatch.setattr(sph.driver.run.Run, "take_step", take_step)


def collections(folder: Path) -> dict[str, str]:
    return {name: (folder / "snapshots" / name).read_text() for name in ("particles.pvd", "grid.pvd")}


def test_a_crashed_run_keeps_a_valid_collection_and_its_resume_equals_an_unbroken_run(unbroken, tmp_path,
                                                                                     monkeypatch) -> None:
    """Crash at step 44: the last checkpoint is step 30, output 4 (step 40) was written after it (its
    writing, beside the steps, ends before the run gives way to the error). The collections on disk
    list exactly the files that exist; the resumed run writes output 4 again and its collections
    equal the unbroken run's character for character (no duplicate entries)."""
    straight = unbroken
    assert straight.steps == 50 and len(straight.records) == 6
    crash_after(monkeypatch, 44)
    with pytest.raises(SystemExit):
        run(COLUMN, tmp_path / "b")
    monkeypatch.undo()
    [folder] = list((tmp_path / "b").iterdir())
    assert load_checkpoint(folder).state.step == 30
    for name in ("particles.pvd", "grid.pvd"):
        entries = read_pvd(folder / "snapshots" / name)
        assert entries == read_pvd(straight.folder / "snapshots" / name)[:5]
        assert all((folder / "snapshots" / file).is_file() for _, file in entries)
    resumed = sph.driver.run.resume(folder)
    assert resumed.status == "complete" and resumed.steps == 50
    assert collections(folder) == collections(straight.folder)
    assert len(read_pvd(folder / "snapshots" / "particles.pvd")) == 6


def test_extending_a_finished_run_continues_its_collections(unbroken, tmp_path) -> None:
    """Run to 0.03 s, then resume to 0.05 s: the same files as an unbroken run to 0.05 s at the same
    times to round-off (the first run's last step was cut to land on 0.03 s, sph.driver.run.resume),
    each time equal to its own .npz's to the last bit, no file listed twice."""
    longer = unbroken
    first = run(COLUMN, tmp_path / "b", **{"scene.t_end": "0.03"})
    assert len(read_pvd(first.folder / "snapshots" / "particles.pvd")) == 4
    extended = sph.driver.run.resume(first.folder, t_end=0.05)
    assert extended.status == "complete"
    for name in ("particles.pvd", "grid.pvd"):
        got = read_pvd(extended.folder / "snapshots" / name)
        want = read_pvd(longer.folder / "snapshots" / name)
        assert [f for _, f in got] == [f for _, f in want] and len({f for _, f in got}) == len(got) == 6
        np.testing.assert_allclose([t for t, _ in got], [t for t, _ in want], rtol=0, atol=1e-12)
        assert [t for t, _ in got] == [float(npz(extended.folder, f"{k:05d}.npz")["t"]) for k in range(6)]
    assert os.path.samefile(extended.folder, first.folder)
