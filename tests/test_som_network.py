"""The four-layer network: structure, selection (eq 13), update, storage, bad input."""

import subprocess
import sys

import numpy as np
import pytest

from kbgrasp import psi
from kbgrasp.som import SCHEMA, Codebook, LayeredNetwork, PsiLayout
from kbgrasp.som.study.datasets import KNIFE_LAYOUT, TABLE_III_DIMS_CM, knife_like
from kbgrasp.tasks import Task


@pytest.fixture(scope="module")
def knife():
    return knife_like(seed=0)


@pytest.fixture(scope="module")
def network(knife):
    return LayeredNetwork(psi.LAYOUT).fit(knife)


def test_structure_of_the_432_set(knife, network):
    cb = network.codebook_
    assert [r.weight.tolist() for r in cb.roots] == [[0.0], [1.0]]
    # the six knives are further apart than delta_max = 0.5 cm: one dims neuron per knife
    for root in cb.roots:
        dims = np.array(sorted(d.weight.tolist() for d in root.children))
        assert np.allclose(dims, sorted(TABLE_III_DIMS_CM.tolist()))
    assert (cb.code_of_row >= 0).all() and np.bincount(cb.code_of_row).sum() == len(knife)
    for j in range(cb.n_codes):
        rows = cb.members(j)
        assert rows.size and np.all(knife[rows, psi.SLICE_T] == cb.codes[j, psi.SLICE_T])
    assert network.n_codes_ == cb.n_codes == cb.codes.shape[0]


def test_same_data_same_codebook_bit_for_bit(knife, network):
    again = LayeredNetwork(psi.LAYOUT).fit(knife).codebook_
    assert again.codes.tobytes() == network.codebook_.codes.tobytes()


def test_select_returns_the_nearest_code_of_the_task(network):
    cb = network.codebook_
    q = psi.yaw_quat(20.0)
    for task in Task:
        j = cb.select(task, (29.5, 3.5, 1.7), q)
        assert cb.codes[j, psi.SLICE_T].tolist() == list(psi.task_code(task))
        assert np.allclose(cb.codes[j, psi.SLICE_D], [29.5, 3.4, 1.7])
        same_task = np.flatnonzero(cb.codes[:, 0] == psi.task_code(task)[0])
        cost = ((cb.codes[same_task, psi.SLICE_D] - [29.5, 3.5, 1.7]) ** 2).sum(1) + np.minimum(
            ((cb.codes[same_task, psi.SLICE_O] - q) ** 2).sum(1), ((cb.codes[same_task, psi.SLICE_O] + q) ** 2).sum(1))
        tied = same_task[cost <= cost.min() + 1e-9]  # layer-4 siblings share (T, D, O)
        assert j in tied
        members = cb.X[cb.code_of_row == j][:, psi.SLICE_O]
        assert all(  # the tie goes to the code whose members lie nearest the query
            np.abs(cb.X[cb.code_of_row == k][:, psi.SLICE_O] @ q).mean() <= np.abs(members @ q).mean() + 0.05
            for k in tied)
        assert cb.select(task, (29.5, 3.5, 1.7), -q) == j  # q and -q are the same rotation


def test_select_never_crosses_tasks(network):
    cb = network.codebook_
    j = cb.select(Task.TOOL_USE, (45.0, 12.0, 4.0), psi.yaw_quat(0.0))  # far from every knife
    assert cb.codes[j, 0] == 1.0


def test_select_batch_equals_select(network):
    cb = network.codebook_
    rng = np.random.default_rng(0)
    m = 200
    tasks = rng.integers(0, 2, m).astype(float)
    dims = TABLE_III_DIMS_CM[rng.integers(0, 6, m)] + rng.normal(0, 0.5, (m, 3))
    quats = psi.canonical_quat(rng.normal(size=(m, 4)))
    batch = cb.select_batch(tasks, dims, quats)
    assert batch.tolist() == [cb.select([t], d, q) for t, d, q in zip(tasks, dims, quats)]


def test_save_load_round_trip(tmp_path, network):
    cb = network.codebook_
    path = tmp_path / "codebook.npz"
    cb.save(path)
    back = Codebook.load(path, psi.LAYOUT)
    assert back.codes.tobytes() == cb.codes.tobytes() and back.X.tobytes() == cb.X.tobytes()
    assert np.array_equal(back.code_of_row, cb.code_of_row)
    assert back.to_bytes() == cb.to_bytes()  # the layout is not stored: the format is as it was
    assert Codebook.from_dict(cb.to_dict()).codes.tobytes() == cb.codes.tobytes()
    assert Codebook.from_bytes(cb.to_bytes(), psi.LAYOUT).select(Task.DELIVERY, (25, 2.5, 1.6), psi.yaw_quat(90)) == \
        cb.select(Task.DELIVERY, (25, 2.5, 1.6), psi.yaw_quat(90))


def test_a_codebook_loaded_without_a_layout_selects_by_bits_only(network):
    cb = network.codebook_
    bare = Codebook.from_bytes(cb.to_bytes())
    assert bare.layout is None
    q = psi.yaw_quat(40.0)
    for task in Task:
        assert bare.select(psi.task_code(task), (29.6, 5.1, 2.1), q) == cb.select(task, (29.6, 5.1, 2.1), q)
        with pytest.raises(ValueError, match="needs a PsiLayout"):
            bare.select(task, (29.6, 5.1, 2.1), q)
    with pytest.raises(ValueError, match="unknown task 'juggling'"):
        cb.select("juggling", (29.6, 5.1, 2.1), q)


def test_a_layout_with_other_columns_is_refused(network):
    two_bits = PsiLayout(slice(0, 2), slice(2, 5), slice(5, 9), slice(9, 25), slice(9, 13))
    with pytest.raises(ValueError, match="not the codebook's"):
        Codebook.from_bytes(network.codebook_.to_bytes(), two_bits)


def test_the_layouts_agree():
    assert KNIFE_LAYOUT == psi.LAYOUT
    assert psi.LAYOUT.width == psi.PSI_WIDTH
    assert psi.GRASP_FIELDS[psi.LAYOUT.hand_quat] == ("hand_qw", "hand_qx", "hand_qy", "hand_qz")
    for task in Task:
        assert psi.LAYOUT.task_bits(task).tobytes() == psi.task_code(task).tobytes()
        assert psi.LAYOUT.task_bits(task.value).tobytes() == psi.task_code(task).tobytes()


@pytest.mark.parametrize("kwargs, words", [
    ({"orientation": slice(5, 9)}, "O columns"), ({"hand_quat": slice(14, 18)}, "hand_quat"),
    ({"task_codes": {"delivery": (0.0, 1.0)}}, "1 bit"), ({"task_codes": {"delivery": (0.5,)}}, "0 or 1"),
])
def test_bad_layouts(kwargs, words):
    base = {"task": slice(0, 1), "dims": slice(1, 4), "orientation": slice(4, 8), "grasp": slice(8, 24),
            "hand_quat": slice(9, 13)}
    with pytest.raises(ValueError, match=words):
        PsiLayout(**{**base, **kwargs})


def test_som_imports_nothing_else_of_kbgrasp():
    code = ("import sys, kbgrasp.som, kbgrasp.som.study.datasets, kbgrasp.som.study.study, kbgrasp.som.study.figures;"
            "print(sorted(m for m in sys.modules if m.startswith('kbgrasp') and not m.startswith('kbgrasp.som')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "['kbgrasp']"  # the parent package only


def test_other_schema_is_refused(tmp_path, network):
    d = network.codebook_.to_dict()
    d["schema"] = "kbgrasp.codebook/0"
    with pytest.raises(ValueError, match="schema 'kbgrasp.codebook/0' is not supported"):
        Codebook.from_dict(d)
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a codebook file"):
        Codebook.load(tmp_path / "junk.npz")
    with pytest.raises(ValueError, match="does not exist"):
        Codebook.load(tmp_path / "missing.npz")
    assert SCHEMA.startswith("kbgrasp.codebook/")


def test_update_touches_only_the_affected_branch(knife):
    cb = LayeredNetwork(psi.LAYOUT).fit(knife).codebook_
    other = cb.roots[0]  # delivery branch
    before = {id(d): d for d in cb.roots[1].children}
    cand = knife[300].copy()  # a tool-use candidate: same knife, a new execution
    cand[psi.SLICE_G] += 0.01
    code = cb.update(cand)
    assert cb.roots[0] is other  # the other task is not re-run
    assert code in range(cb.n_codes) and cb.X.shape[0] == len(knife) + 1
    assert cb.code_of_row[-1] == code and cb.codes[code, 0] == 1.0
    kept = [d for d in cb.roots[1].children if any(c is d.children for c in (b.children for b in before.values()))]
    assert len(kept) == 5  # five of the six knives' sub-branches are reused as they were


def test_update_with_a_similar_novel_knife_joins_its_generalized_model(knife):
    cb = LayeredNetwork(psi.LAYOUT).fit(knife).codebook_
    n_dims = len(cb.roots[0].children)
    cand = knife[0].copy()
    cand[psi.SLICE_D] = (21.1, 3.4, 1.5)  # Table IV novel knife 3: 1.4 cm from training knife 6
    code = cb.update(cand)
    assert len(cb.roots[0].children) == n_dims  # within delta_max = 3 cm: no new model
    assert np.linalg.norm(cb.codes[code, psi.SLICE_D] - (21.1, 3.4, 1.5)) < 3.0


def test_update_with_a_far_knife_grows_a_dims_neuron(knife):
    cb = LayeredNetwork(psi.LAYOUT).fit(knife).codebook_
    n_dims = len(cb.roots[0].children)
    cand = knife[0].copy()
    cand[psi.SLICE_D] = (40.0, 12.0, 3.5)  # a cleaver, far from every training knife
    code = cb.update(cand)
    assert len(cb.roots[0].children) == n_dims + 1
    assert np.allclose(cb.codes[code, psi.SLICE_D], (40.0, 12.0, 3.5))
    assert cb.select(Task.DELIVERY, (40.0, 12.0, 3.5), cand[psi.SLICE_O]) == code


def test_any_task_width(knife):
    # two task bits, as Section VI-B writes the tasks: (0,0) and (0,1)
    X = np.column_stack([np.zeros(len(knife)), knife])
    net = LayeredNetwork(PsiLayout(slice(0, 2), slice(2, 5), slice(5, 9), slice(9, 25), slice(9, 13))).fit(X)
    one_bit = LayeredNetwork(psi.LAYOUT).fit(knife)
    assert net.n_codes_ == one_bit.n_codes_
    assert np.array_equal(net.codebook_.codes[:, 1:], one_bit.codebook_.codes)
    j = net.codebook_.select([0, 1], (29.6, 8.4, 2.8), psi.yaw_quat(0))
    assert net.codebook_.codes[j, :2].tolist() == [0.0, 1.0]
    with pytest.raises(ValueError, match="names no tasks"):
        net.codebook_.select(Task.DELIVERY, (29.6, 8.4, 2.8), psi.yaw_quat(0))


@pytest.mark.parametrize("change, words", [
    (lambda X: X[:, :23], "has 23 columns, expected 24"),
    (lambda X: np.where(np.arange(24) == 5, np.nan, X), "NaN or inf"),
    (lambda X: np.where(np.arange(24) == 0, 0.5, X), "task bits"),
    (lambda X: np.where(np.arange(24) == 4, 2.0, X), "unit quaternions"),
])
def test_bad_candidates(knife, change, words):
    with pytest.raises(ValueError, match=words):
        LayeredNetwork(psi.LAYOUT).fit(change(knife[:20]))


@pytest.mark.parametrize("kwargs, words", [
    ({"dims_delta": (0.0, 0.1)}, "delta_max"), ({"grasp_delta": (1.0, -1.0)}, "delta_min"),
    ({"sigma_k": (1.0, 0.0, 1.0)}, r"sigma_k\[layer 3\]"), ({"sigma_h0": (1.0, 1.0)}, "one value or three"),
    ({"log_base": 1.0}, "log_base"),
])
def test_bad_parameters(knife, kwargs, words):
    with pytest.raises(ValueError, match=words):
        LayeredNetwork(psi.LAYOUT, **kwargs).fit(knife[:20])
    with pytest.raises(TypeError, match="PsiLayout"):
        LayeredNetwork(psi.SLICE_T).fit(knife[:20])


def test_select_rejects_bad_queries(network):
    cb = network.codebook_
    with pytest.raises(ValueError, match="finite"):
        cb.select(Task.DELIVERY, (np.nan, 3, 1), psi.yaw_quat(0))
    with pytest.raises(ValueError, match="dims must have 3"):
        cb.select(Task.DELIVERY, (3, 1), psi.yaw_quat(0))
    with pytest.raises(ValueError, match="1 bit"):
        cb.select([0, 1], (29, 3, 1), psi.yaw_quat(0))
