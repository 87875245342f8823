"""Part loading: mass properties, units, and every kind of bad input."""
import numpy as np
import pytest

from cadgrasp import load_part
from cadgrasp.cad import shapes
from cadgrasp.core.errors import InputError

from conftest import SHARED_CAD


def test_box_mass_centre_and_inertia(write_part):
    a, b, c = 100.0, 60.0, 20.0
    part = load_part(write_part(shapes.box(a, b, c, 10, 20, 30)))
    volume = a * b * c
    assert part.volume == pytest.approx(volume, rel=1e-9)
    assert part.mass == pytest.approx(volume * 7.85e-3, rel=1e-9)  # g, steel
    np.testing.assert_allclose(part.centre_of_mass, [10 + a / 2, 20 + b / 2, 30 + c / 2], atol=1e-9)
    m = part.mass
    expected = np.diag([m * (b * b + c * c) / 12, m * (a * a + c * c) / 12, m * (a * a + b * b) / 12])
    np.testing.assert_allclose(part.inertia, expected, rtol=1e-9, atol=1e-6)


def test_material_and_density(write_part):
    path = write_part(shapes.box(10, 10, 10))
    assert load_part(path, material="aluminium").mass == pytest.approx(1000 * 2.70e-3)
    assert load_part(path, density=1.0).mass == pytest.approx(1.0)
    with pytest.raises(InputError, match="unknown material"):
        load_part(path, material="unobtainium")
    with pytest.raises(InputError, match="density"):
        load_part(path, density=-1)


def test_mesh_normals_point_out(write_part):
    part = load_part(write_part(shapes.cut(shapes.box(40, 40, 40), shapes.cylinder(8, 50, (20, 20, -5)))))
    assert part.mesh.is_watertight
    assert part.mesh.volume == pytest.approx(part.volume, rel=1e-3)  # positive: outward winding


@pytest.mark.parametrize("unit, factor", [("INCH", 25.4), ("M", 1000.0)])
def test_inch_and_metre_files_read_in_mm(write_part, unit, factor):
    shape = shapes.box(50.8, 25.4, 12.7)
    mm = load_part(write_part(shape, "mm"))
    other = load_part(write_part(shape, unit.lower(), unit))
    assert other.file_unit.lower().startswith({"INCH": "inch", "M": "m"}[unit])
    np.testing.assert_allclose(other.mesh.bounds, mm.mesh.bounds, atol=1e-6)
    assert other.mass == pytest.approx(mm.mass, rel=1e-9)


def test_unit_override_rescales(write_part):
    path = write_part(shapes.box(2, 1, 1))  # numbers meant as inches, header says mm
    part = load_part(path, unit="inch")
    np.testing.assert_allclose(part.extent, [50.8, 25.4, 25.4], atol=1e-6)


def _error(path, **kw) -> str:
    with pytest.raises(InputError) as info:
        load_part(path, **kw)
    message = str(info.value)
    assert "\n" not in message and str(path) in message
    return message


def test_bad_inputs_name_the_problem(tmp_path, write_part):
    assert "not found" in _error(tmp_path / "missing.step")
    (tmp_path / "part.txt").write_text("hello")
    assert "not a STEP file" in _error(tmp_path / "part.txt")
    (tmp_path / "empty.step").write_bytes(b"")
    assert "empty" in _error(tmp_path / "empty.step")
    (tmp_path / "junk.step").write_text("this is not step at all")
    assert "ISO-10303-21" in _error(tmp_path / "junk.step")
    (tmp_path / "corrupt.stp").write_text("ISO-10303-21;\nHEADER;\nFILE_DESCRIPTION((''),'2;1');\nENDSEC;\nDATA;\n#1=FOO(")
    message = _error(tmp_path / "corrupt.stp")
    assert "corrupt" in message or "no geometry" in message
    surface = write_part(shapes.planar_face([(0, 0), (10, 0), (10, 10)]), "surface")
    assert "no solid" in _error(surface)
    assert "folder" in _error(tmp_path)


@pytest.mark.skipif(not (SHARED_CAD / "caxif_as1_assembly.stp").exists(), reason="shared parts absent")
def test_assembly_is_refused_unless_allowed():
    path = SHARED_CAD / "caxif_as1_assembly.stp"
    assert "assembly" in _error(path)
    part = load_part(path, allow_assembly=True)
    assert part.n_solids == 18


@pytest.mark.skipif(not (SHARED_CAD / "caxif_gd1_block_inch.stp").exists(), reason="shared parts absent")
def test_real_inch_file_is_in_mm():
    part = load_part(SHARED_CAD / "caxif_gd1_block_inch.stp")
    np.testing.assert_allclose(sorted(part.extent), sorted([3.0 * 25.4, 2.0 * 25.4, 1.0 * 25.4]), atol=0.01)
