"""Pose-graph file formats: g2o / TORO / iSAM layouts, gzip, errors with file:line, g2o round trip."""
from __future__ import annotations

import gzip

import numpy as np
import pytest

from rsm_graph.errors import InputError
from rsm_graph.graph import Edge, PoseGraph
from rsm_graph.io.g2o import read_graph, write_g2o

# A non-diagonal information matrix makes every layout mix-up visible.
INFO = np.array([[10.0, 2.0, 0.5], [2.0, 20.0, 1.5], [0.5, 1.5, 30.0]])
G2O_ORDER = (INFO[0, 0], INFO[0, 1], INFO[0, 2], INFO[1, 1], INFO[1, 2], INFO[2, 2])
TORO_ORDER = (INFO[0, 0], INFO[0, 1], INFO[1, 1], INFO[2, 2], INFO[0, 2], INFO[1, 2])


def _line(tag, i, j, meas, info6):
    return f"{tag} {i} {j} " + " ".join(str(v) for v in (*meas, *info6)) + "\n"


def test_g2o_layout(tmp_path):
    p = tmp_path / "g.g2o"
    p.write_text("# comment\nVERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0.5 0.1\nFIX 0\n"
                 + _line("EDGE_SE2", 0, 1, (1, 0.5, 0.1), G2O_ORDER))
    g = read_graph(p)
    assert g.fmt == "g2o" and sorted(g.vertices) == [0, 1]
    np.testing.assert_array_equal(g.vertices[1], [1, 0.5, 0.1])
    (e,) = g.edges
    assert (e.i, e.j) == (0, 1)
    np.testing.assert_array_equal(e.measurement, [1, 0.5, 0.1])
    np.testing.assert_array_equal(e.information, INFO)


def test_toro_layout_reordered(tmp_path):
    p = tmp_path / "g.toro"
    p.write_text("VERTEX2 0 0 0 0\nVERTEX2 5 1 0 0\n" + _line("EDGE2", 0, 5, (1, 0, 0), TORO_ORDER))
    g = read_graph(p)
    assert g.fmt == "toro"
    np.testing.assert_array_equal(g.edges[0].information, INFO)


def test_isam_odometry_and_edge2_in_g2o_order_gzip_edges_only(tmp_path):
    p = tmp_path / "g.txt.gz"
    with gzip.open(p, "wt") as fh:
        fh.write(_line("ODOMETRY", 0, 1, (1, 0, 0), G2O_ORDER) + _line("EDGE2", 1, 7, (0, 1, 0), G2O_ORDER))
    g = read_graph(p)
    assert g.fmt == "isam" and g.vertices == {} and g.node_ids() == [0, 1, 7]
    for e in g.edges:
        np.testing.assert_array_equal(e.information, INFO)
    np.testing.assert_array_equal(g.odometry_mask(), [True, False])


def test_edge2_only_file_in_g2o_order_is_detected(tmp_path):
    # iSAM writes EDGE2 with the g2o order; "50 0 0 50 0 100" is not PD read as TORO (I22 = 0).
    p = tmp_path / "city.txt"
    p.write_text("EDGE2 0 1 1 0 0 50 0 0 50 0 100\nEDGE2 1 2 1 0 0 50 0 0 50 0 100\n")
    g = read_graph(p)
    assert g.fmt == "isam"
    np.testing.assert_array_equal(g.edges[0].information, np.diag([50.0, 50.0, 100.0]))


@pytest.mark.parametrize("text, line, needle", [
    ("VERTEX_SE2 0 0 0\n", 1, "expected 3 fields"),
    ("VERTEX_SE2 0 0 0 0\nVERTEX_SE2 0 1 0 0\n", 2, "duplicate vertex id 0"),
    ("VERTEX_SE2 a 0 0 0\n", 1, "vertex id must be an integer"),
    ("VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 0 0 0\nEDGE_SE2 0 1 1 0 0 1 0 0 1 0\n", 3, "expected 9 fields"),
    ("VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 0 0 0\nEDGE_SE2 0 1 1 0 zz 1 0 0 1 0 1\n", 3, "not a number"),
    ("VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 0 0 0\nEDGE_SE2 0 1 1 0 0 1 0 0 -1 0 1\n", 3, "not positive definite"),
    ("VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 0 0 0\nEDGE_SE2 0 1 1 0 inf 1 0 0 1 0 1\n", 3, "non-finite"),
    ("VERTEX_SE2 0 0 0 0\nEDGE_SE2 0 3 1 0 0 1 0 0 1 0 1\n", 2, "vertex 3, which the file does not define"),
    ("EDGE_SE2 2 2 1 0 0 1 0 0 1 0 1\n", 1, "to itself"),
    ("VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\n", 1, "3D graphs are not supported"),
    ("VERTEX_SE2 0 0 0 0\nLANDMARK 0 1 1 1 1 0 1\n", 2, "landmark"),
    ("VERTEX_SE2 0 0 0 0\nBOGUS 1 2\n", 2, "unknown tag 'BOGUS'"),
    ("EDGE2 0 1 1 0 0 1 5 1 1 0 0\n", 1, "not positive definite in the TORO layout"),
    ("# nothing\n", None, "no vertices or edges"),
])
def test_bad_input_names_file_and_line(tmp_path, text, line, needle):
    p = tmp_path / "bad.g2o"
    p.write_text(text)
    with pytest.raises(InputError) as exc:
        read_graph(p)
    msg = str(exc.value)
    assert needle in msg, msg
    assert msg.startswith(f"{p}:{line}:" if line else f"{p}:"), msg


def test_missing_binary_and_directory(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        read_graph(tmp_path / "none.g2o")
    with pytest.raises(InputError, match="folder"):
        read_graph(tmp_path)
    b = tmp_path / "bin.g2o"
    b.write_bytes(b"\xff\xfe\x00\x81garbage")
    with pytest.raises(InputError):
        read_graph(b)


def _graph():
    rng = np.random.default_rng(0)
    vertices = {k: np.array([k * 1.1, np.sin(k), 0.3 * k - 1.0]) for k in range(6)}
    edges = tuple(Edge(k, k + 1, rng.normal(size=3), INFO * (k + 1)) for k in range(5)) + (
        Edge(0, 5, np.array([1 / 3, -2 / 7, np.pi - 1e-9]), INFO),)
    return PoseGraph(nodes=vertices, edges=edges)


def test_write_read_round_trip_is_exact(tmp_path):
    g = _graph()
    p = tmp_path / "out" / "g.g2o"
    write_g2o(p, g)
    h = read_graph(p)
    assert h.vertices.keys() == g.vertices.keys()
    for k in g.vertices:
        np.testing.assert_array_equal(h.vertices[k], g.vertices[k])
    for a, b in zip(g.edges, h.edges):
        assert (a.i, a.j) == (b.i, b.j)
        np.testing.assert_array_equal(a.measurement, b.measurement)
        np.testing.assert_array_equal(a.information, b.information)
    assert [q.name for q in p.parent.iterdir()] == ["g.g2o"]  # no temp files left


def test_written_graph_loads_in_gtsam_readG2o_with_same_numbers(tmp_path):
    import gtsam

    g = _graph()
    p = tmp_path / "g.g2o"
    write_g2o(p, g)
    fg, values = gtsam.readG2o(str(p), False)
    assert values.size() == 6 and fg.size() == 6
    for k, v in g.vertices.items():
        pose = values.atPose2(k)
        np.testing.assert_allclose([pose.x(), pose.y(), pose.theta()], v, atol=1e-12)
    for idx, e in enumerate(g.edges):
        f = fg.at(idx)
        assert list(f.keys()) == [e.i, e.j]
        m = f.measured()
        np.testing.assert_allclose([m.x(), m.y(), m.theta()], e.measurement, atol=1e-9)
        R = f.noiseModel().R()
        np.testing.assert_allclose(R.T @ R, e.information, rtol=1e-9)


def test_failed_write_leaves_previous_file(tmp_path):
    p = tmp_path / "g.g2o"
    p.write_text("old")
    bad = PoseGraph(nodes={0: np.zeros(3)}, edges=(Edge(0, 1, None, INFO),))
    with pytest.raises(TypeError):
        write_g2o(p, bad)
    assert p.read_text() == "old" and len(list(tmp_path.iterdir())) == 1


def _sorted_arrays(g):
    ij, m, info = g.arrays()
    order = np.lexsort((m[:, 0], ij[:, 1], ij[:, 0]))
    return ij[order], m[order], info[order]


def test_same_benchmark_reads_identically_from_every_format(shared_data):
    pg = shared_data / "posegraph"
    g2o = read_graph(pg / "vertigo" / "manhattan-olson" / "manhattanOlson3500.g2o")
    isam = read_graph(pg / "isam" / "manhattanOlson3500.txt")
    assert isam.fmt == "isam" and len(isam.edges) == len(g2o.edges) == 5598
    ij_a, m_a, i_a = _sorted_arrays(g2o)  # the two files list the edges in different orders
    ij_b, m_b, i_b = _sorted_arrays(isam)
    np.testing.assert_array_equal(ij_a, ij_b)
    np.testing.assert_allclose(m_a, m_b, atol=1e-5)
    np.testing.assert_allclose(i_a, i_b, rtol=1e-5)
    toro = read_graph(pg / "risam" / "csail.toro")
    csail = read_graph(pg / "risam" / "csail.g2o")
    assert toro.fmt == "toro"
    np.testing.assert_allclose(toro.arrays()[2], csail.arrays()[2], rtol=1e-6)  # non-diagonal information
    city = read_graph(pg / "sesync" / "city10000.g2o.gz")
    assert len(city.vertices) == 10000 and len(city.edges) == 20687
