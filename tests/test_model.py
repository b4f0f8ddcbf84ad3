"""BlendshapeModel: construction, validation, sparse storage and derived quantities."""

import numpy as np
import pytest
import scipy.sparse as sp
from reference import random_model

from blendatten_core import BlendshapeModel


def test_dense_and_sparse_deltas_are_the_same_model(rng):
    neutral = rng.normal(size=(6, 3))
    dense = rng.normal(size=(2, 6, 3))
    dense[0, 2:] = 0.0
    sparse = sp.csr_matrix(dense.reshape(2, 18).T)  # rows x0, y0, z0, x1, ...
    a = BlendshapeModel(neutral, dense, ["a", "b"])
    b = BlendshapeModel(neutral, sparse, ["a", "b"])
    assert np.array_equal(a.deltas.toarray(), b.deltas.toarray())
    assert a.deltas.nnz == 6 + 18  # stored sparse: zeros dropped
    assert np.array_equal(a.dense_deltas(), dense)
    w = np.array([0.3, -0.5])
    assert np.allclose(a.blend(w), neutral + 0.3 * dense[0] - 0.5 * dense[1])


def test_row_layout_is_vertex_major(rng):
    dense = np.zeros((1, 4, 3))
    dense[0, 2, 1] = 7.0  # vertex 2, axis y
    model = BlendshapeModel(np.zeros((4, 3)), dense, ["t"])
    assert model.deltas[3 * 2 + 1, 0] == 7.0
    assert np.array_equal(model.selected_rows([7]), [[7.0]])


def test_whole_face_targets_become_deltas(rng):
    neutral = rng.normal(size=(5, 3))
    shapes = neutral[None] + rng.normal(size=(2, 5, 3))
    model = BlendshapeModel.from_whole_face(neutral, shapes, ["a", "b"])
    assert np.allclose(model.dense_deltas(), shapes - neutral[None])
    assert np.allclose(model.blend([1.0, 0.0]), shapes[0])
    with pytest.raises(ValueError, match="whole-face"):
        BlendshapeModel.from_whole_face(neutral, shapes[:, :4], ["a", "b"])


def test_gram_is_dt_d(rng):
    model = random_model(rng, sparsity=0.5)
    D = model.deltas.toarray()
    assert np.allclose(model.gram, D.T @ D)
    assert model.gram is model.gram  # computed once


@pytest.mark.parametrize("threads", [1, 3, 50], ids=["one", "three", "more-than-blocks"])
def test_gram_in_blocks_on_threads_is_exact_symmetric_and_tells_its_progress(
    rng, monkeypatch, threads
):
    """Blocks of columns against the targets before them, on several threads at once: the same
    values as the product of the dense matrices, mirrored exactly, progress rising to 1."""
    from blendatten_core import model as model_module

    monkeypatch.setattr(model_module, "GRAM_THREADS", 64)
    model = random_model(rng, n=300, m=61, sparsity=0.7)
    D = model.deltas.toarray()
    fractions = []
    G = model.compute_gram(fractions.append, threads=threads)
    np.testing.assert_allclose(G, D.T @ D, rtol=1e-12, atol=1e-12 * np.abs(D.T @ D).max())
    assert np.array_equal(G, G.T)
    assert len(fractions) == 21 and np.all(np.diff(fractions) > 0) and fractions[-1] == 1.0


def test_a_gram_whose_progress_fails_stops_and_keeps_nothing(rng):
    model = random_model(rng, n=300, m=61, sparsity=0.7)
    calls = []

    def failing(fraction):
        calls.append(fraction)
        raise MemoryError("no room")

    with pytest.raises(MemoryError, match="no room"):
        model.compute_gram(failing, threads=2)
    assert len(calls) < 21  # the blocks not begun were cancelled
    assert "_gram" not in model.__dict__
    assert np.allclose(model.gram, model.deltas.toarray().T @ model.deltas.toarray())


def test_ranges_default_and_custom(rng):
    model = random_model(rng, m=3)
    assert np.array_equal(model.ranges, [[0, 1]] * 3)
    custom = BlendshapeModel(model.neutral, model.deltas, model.names, ranges={"t1": (-1, 1)})
    assert np.array_equal(custom.ranges, [[0, 1], [-1, 1], [0, 1]])
    with pytest.raises(ValueError, match="empty"):
        BlendshapeModel(model.neutral, model.deltas, model.names, ranges={"t1": (1, 1)})
    with pytest.raises(ValueError, match="unknown target name 'tt1'; did you mean t1"):
        BlendshapeModel(model.neutral, model.deltas, model.names, ranges={"tt1": (0, 1)})


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (dict(neutral=np.zeros((4, 2))), r"neutral must have shape \(n, 3\)"),
        (dict(deltas=np.zeros((2, 5, 3))), r"deltas must have shape"),
        (dict(deltas=sp.csc_matrix((13, 2))), r"sparse deltas must have shape"),
        (dict(neutral=np.full((4, 3), np.nan)), "neutral contains NaN"),
        (dict(deltas=np.full((2, 4, 3), np.inf)), "deltas contain NaN or Inf"),
        (dict(names=["a", "a"]), "duplicate target names: a"),
        (dict(names=["a", ""]), "non-empty"),
        (dict(names=[], deltas=np.zeros((0, 4, 3))), "zero targets"),
        (dict(faces=[[0, 1, 9]]), "face vertex index out of range"),
        (dict(faces=[[0.0, 1.0, 2.0]]), "faces must be integers"),
    ],
)
def test_bad_input_names_the_problem(change, message):
    args = dict(neutral=np.zeros((4, 3)), deltas=np.ones((2, 4, 3)), names=["a", "b"])
    args.update(change)
    faces = args.pop("faces", None)
    with pytest.raises(ValueError, match=message):
        BlendshapeModel(args["neutral"], args["deltas"], args["names"], faces=faces)


def test_weight_vector_and_close_matches(rng):
    model = random_model(rng, m=3, names=["jawOpen", "jawLeft", "mouthClose"])
    assert np.array_equal(model.weight_vector({"jawLeft": 0.5}), [0, 0.5, 0])
    with pytest.raises(ValueError, match="did you mean jawOpen"):
        model.weight_vector({"jawOpn": 1.0})
    assert model.weight_mapping([1, 2, 3]) == {"jawOpen": 1.0, "jawLeft": 2.0, "mouthClose": 3.0}


def test_active_coordinates_and_moved_vertices():
    deltas = np.zeros((2, 5, 3))
    deltas[0, 1, 0] = 1.0
    deltas[0, 2, 2] = 1e-7  # below 1e-6 of the largest |delta|: inactive noise
    deltas[1, 3] = [0.0, 2.0, 2.0]
    model = BlendshapeModel(np.zeros((5, 3)), deltas, ["a", "b"])
    assert np.flatnonzero(model.active_coordinates).tolist() == [3, 10, 11]
    assert model.moved_vertices.tolist() == [1, 1]


def test_adjacency_and_mirror():
    # A strip of two triangles, symmetric across x = 0.
    neutral = np.array([[-1, 0, 0], [1, 0, 0], [-1, 1, 0], [1, 1, 0], [0, 2, 0]], float)
    faces = [[0, 1, 2], [1, 3, 2], [2, 3, 4]]
    model = BlendshapeModel(neutral, np.ones((1, 5, 3)), ["t"], faces=faces)
    adjacency = model.vertex_adjacency.toarray()
    assert adjacency[0].nonzero()[0].tolist() == [1, 2]
    assert (adjacency == adjacency.T).all()
    assert model.mirror_map().tolist() == [1, 0, 3, 2, 4]
    with pytest.raises(ValueError, match="no faces"):
        _ = BlendshapeModel(neutral, np.ones((1, 5, 3)), ["t"]).vertex_adjacency


def test_a_thousand_targets_on_fifty_thousand_vertices_fit_in_memory():
    """Real targets move a few percent of the vertices; storage must scale with that."""
    rng = np.random.default_rng(0)
    n, m = 50_000, 1000
    columns = []
    for _ in range(m):
        start = rng.integers(0, n - 2500)
        rows = np.arange(3 * start, 3 * (start + 2500))  # a 5% patch
        columns.append((rows, rng.normal(size=rows.size)))
    indptr = np.cumsum([0] + [rows.size for rows, _ in columns])
    D = sp.csc_matrix(
        (np.concatenate([v for _, v in columns]), np.concatenate([r for r, _ in columns]), indptr),
        shape=(3 * n, m),
    )
    model = BlendshapeModel(np.zeros((n, 3)), D, [f"t{k}" for k in range(m)])
    D = model.deltas
    stored = D.data.nbytes + D.indices.nbytes + D.indptr.nbytes
    dense = 3 * n * m * 8
    assert stored < 0.1 * dense  # 90 MB instead of 1.2 GB
    assert model.gram.shape == (m, m)
