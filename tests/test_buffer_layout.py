"""coop_drake.numerics.buffer_layout: one description of a flat buffer gives its sizes,
offsets, numpy views and the numba views function; bad use is a clear error."""

import math
import os
import pathlib
import subprocess
import sys
import textwrap

import numba
import numpy as np
import pytest

from coop_drake.numerics.buffer_layout import BufferLayout

LAYOUT = BufferLayout("example", [
    ("R", ("k", 3, 3), "orientations"),
    ("xdot", (6,)),
    ("J", ("k", 6, "m"), "Jacobians"),
    ("G", (6, "6*k")),
    ("G_pinv", ("6*k", 6)),
    ("bodies", ("k", "B", 3)),
    ("tail", ("m",)),
], dimensions=("k", "m", "B"))
DIMS = [dict(k=1, m=6, B=8), dict(k=2, m=7, B=8), dict(k=3, m=9, B=2), dict(k=0, m=0, B=0)]


def _expected_shapes(k, m, B):
    return {"R": (k, 3, 3), "xdot": (6,), "J": (k, 6, m), "G": (6, 6 * k), "G_pinv": (6 * k, 6),
            "bodies": (k, B, 3), "tail": (m,)}


def test_description():
    assert LAYOUT.names == ("R", "xdot", "J", "G", "G_pinv", "bodies", "tail")
    assert LAYOUT.dimensions == ("k", "m", "B")
    assert BufferLayout("x", [("a", ("n", "k")), ("b", ("k",))]).dimensions == ("n", "k")  # first appearance
    assert LAYOUT.shape_of("G") == (6, "6*k") and LAYOUT.shape_of("xdot") == (6,)
    assert LAYOUT.description("J") == "Jacobians" and LAYOUT.description("G") == ""
    assert LAYOUT.summary("J") == "(k, 6, m) Jacobians" and LAYOUT.summary("tail") == "(m,)"
    assert len(LAYOUT) == 7 and "J" in LAYOUT and "K" not in LAYOUT
    assert LAYOUT.fields_between("J", "G_pinv") == ("J", "G", "G_pinv")


@pytest.mark.parametrize("dims", DIMS, ids=str)
def test_sizes_offsets_and_slices(dims):
    expected = _expected_shapes(**dims)
    assert LAYOUT.shapes(**dims) == expected
    slices = LAYOUT.slices(**dims)
    offsets = LAYOUT.offsets(**dims)
    start = 0
    for name in LAYOUT.names:  # consecutive, in order, each as long as its shape
        assert slices[name] == slice(start, start + math.prod(expected[name]))
        assert offsets[name] == start
        assert LAYOUT.slice(name, **dims) == slices[name]
        start = slices[name].stop
    assert LAYOUT.size(**dims) == start == sum(math.prod(s) for s in expected.values())
    assert LAYOUT.zeros(**dims).shape == (start,)
    assert LAYOUT.span("J", "G_pinv", **dims) == slice(slices["J"].start, slices["G_pinv"].stop)


def test_sizes_of_a_layout_without_dimensions():
    fixed = BufferLayout("fixed", [("a", (3,)), ("b", (2, 2))])
    assert fixed.dimensions == () and fixed.size() == 7
    assert fixed.slices() == {"a": slice(0, 3), "b": slice(3, 7)}


@pytest.mark.parametrize("dims", DIMS, ids=str)
def test_views_are_views_of_the_buffer_in_order(dims):
    size = LAYOUT.size(**dims)
    buf = np.arange(size, dtype=float)
    views = LAYOUT.views(buf, **dims)
    assert isinstance(views, LAYOUT.views_type) and views._fields == LAYOUT.names
    expected = _expected_shapes(**dims)
    for name, view in views._asdict().items():
        assert view.shape == expected[name]
        assert view.size == 0 or (np.shares_memory(view, buf) and view.base is not None)
        np.testing.assert_array_equal(view.ravel(), buf[LAYOUT.slice(name, **dims)])  # row-major
    # Together they cover the buffer exactly once, in order.
    np.testing.assert_array_equal(np.concatenate([v.ravel() for v in views]), buf)
    if dims["k"] > 0:  # writing through a view writes the buffer
        views.J[-1, 5, -1] = -1.0
        assert buf[LAYOUT.slice("J", **dims).stop - 1] == -1.0
        span = buf[LAYOUT.span("J", "G", **dims)]
        assert np.shares_memory(span, views.J) and np.shares_memory(span, views.G)


@pytest.mark.parametrize("dims", DIMS, ids=str)
def test_numba_views_equal_the_numpy_views(dims):
    buf = np.random.default_rng(0).normal(size=LAYOUT.size(**dims))
    fast = LAYOUT.numba_views(buf, *(dims[d] for d in LAYOUT.dimensions))
    slow = LAYOUT.views(buf, **dims)
    assert isinstance(fast, LAYOUT.views_type)
    for name in LAYOUT.names:
        a, b = getattr(fast, name), getattr(slow, name)
        assert a.shape == b.shape, name
        np.testing.assert_array_equal(a, b, err_msg=name)
        assert a.size == 0 or np.shares_memory(a, buf), name
    assert LAYOUT.numba_views is LAYOUT.numba_views  # made once


_views = LAYOUT.numba_views


@numba.njit
def _write_through_numba_views(buf, k, m, B):
    v = _views(buf, k, m, B)
    v.J[k - 1, 2, m - 1] = 1.5
    v.G_pinv[6 * k - 1, 0] = 2.5
    v.tail[0] = 3.5
    return v.xdot.shape[0] + v.bodies.shape[1]


def test_a_kernel_writes_through_the_generated_views_where_numpy_reads():
    dims = dict(k=2, m=7, B=5)
    buf = LAYOUT.zeros(**dims)
    assert _write_through_numba_views(buf, 2, 7, 5) == 6 + 5
    v = LAYOUT.views(buf, **dims)
    assert v.J[1, 2, 6] == 1.5 and v.G_pinv[11, 0] == 2.5 and v.tail[0] == 3.5
    assert np.count_nonzero(buf) == 3


def test_generated_source_names_the_fields():
    src = LAYOUT.numba_views_source
    assert src.startswith("def example_views(buf, k, m, B):")
    for name in LAYOUT.names:
        assert f"# {name}" in src
    assert ".reshape((6, 6 * k))" in src and ".reshape((k, 6, m))" in src


def test_component_names():
    layout = BufferLayout("state", [("position", (3,)), ("quaternion", (4,)), ("M", (2, "n"))])
    names = layout.component_names({"position": "xyz", "quaternion": "wxyz"}, n=2)
    assert names == ("position_x", "position_y", "position_z", "quaternion_w", "quaternion_x", "quaternion_y",
                     "quaternion_z", "M_0_0", "M_0_1", "M_1_0", "M_1_1")
    assert len(names) == layout.size(n=2)
    with pytest.raises(ValueError, match="3 labels for field 'quaternion'"):
        layout.component_names({"quaternion": "xyz"}, n=2)
    with pytest.raises(KeyError, match="no field 'nope'"):
        layout.component_names({"nope": "x"}, n=2)


@pytest.mark.parametrize("dims, message", [
    (dict(k=2, m=7), "needs the dimension\\(s\\) B"),
    (dict(k=2, m=7, B=8, n=3), "has no dimension 'n' \\(its dimensions: k, m, B\\)"),
    (dict(k=-1, m=7, B=8), "dimension k must be >= 0, got -1"),
    (dict(k=2.0, m=7, B=8), "dimension k must be an int, got 2.0"),
    (dict(k=True, m=7, B=8), "dimension k must be an int"),
])
def test_bad_dimensions_are_named(dims, message):
    for call in (LAYOUT.size, LAYOUT.slices, LAYOUT.shapes):
        with pytest.raises(ValueError, match=message):
            call(**dims)
    with pytest.raises(ValueError, match=message):
        LAYOUT.views(np.zeros(10), **dims)


def test_numpy_integer_dimensions_are_accepted():
    assert LAYOUT.size(k=np.int64(2), m=np.int32(7), B=8) == LAYOUT.size(k=2, m=7, B=8)


def test_unknown_field_is_named():
    for call in (lambda: LAYOUT.slice("Jdot", k=1, m=1, B=1), lambda: LAYOUT.shape_of("Jdot"),
                 lambda: LAYOUT.span("R", "Jdot", k=1, m=1, B=1), lambda: LAYOUT.description("Jdot")):
        with pytest.raises(KeyError, match="layout 'example' has no field 'Jdot'; its fields: R, xdot, J"):
            call()
    with pytest.raises(ValueError, match="'R' comes before 'J'"):
        LAYOUT.span("J", "R", k=1, m=1, B=1)
    with pytest.raises(AttributeError):
        _ = LAYOUT.views(LAYOUT.zeros(k=1, m=1, B=1), k=1, m=1, B=1).Jdot


def test_bad_buffers_are_refused():
    dims = dict(k=2, m=7, B=8)
    size = LAYOUT.size(**dims)
    for buf, got in ((np.zeros(size - 1), f"shape \\({size - 1},\\)"), (np.zeros((1, size)), "shape \\(1,"),
                     (np.zeros(2 * size)[::2], "a non-contiguous array"), (list(range(size)), "a list")):
        with pytest.raises(ValueError, match=f"contiguous 1-D array of size {size} \\(k=2, m=7, B=8\\), got {got}"):
            LAYOUT.views(buf, **dims)


@pytest.mark.parametrize("name, fields, dimensions, message", [
    ("bad name", [("a", (1,))], None, "name must be an identifier"),
    ("x", [], None, "has no fields"),
    ("x", [("a", (1,)), ("a", (2,))], None, "field 'a' appears twice"),
    ("x", [("1a", (1,))], None, "field name '1a' must be an identifier"),
    ("x", [("_a", (1,))], None, "field name '_a'"),
    ("x", [("class", (1,))], None, "field name 'class'"),
    ("x", [("a", ())], None, "empty shape; use \\(1,\\) for a scalar"),
    ("x", [("a", (-1,))], None, "shape entry -1 of field 'a'"),
    ("x", [("a", (1.5,))], None, "shape entry 1.5 of field 'a'"),
    ("x", [("a", ("k+1",))], None, "shape entry 'k\\+1' of field 'a'"),
    ("x", [("a", ("_k",))], None, "shape entry '_k'"),
    ("x", [("a", ("buf",))], None, "shape entry 'buf'"),
    ("x", [("a", ("k", "m"))], ("k",), "dimensions \\('k',\\) must list each of the dimensions"),
    ("x", [("a", "k", "doc", "extra")], None, "each field is \\(name, shape\\)"),
])
def test_bad_descriptions_are_named(name, fields, dimensions, message):
    with pytest.raises(ValueError, match=message):
        BufferLayout(name, fields, dimensions=dimensions)


def test_a_field_may_share_its_name_with_a_dimension():
    layout = BufferLayout("out", [("P_r_dot", ("s_r",)), ("s_r", ("n",))], dimensions=("n", "s_r"))
    buf = np.arange(5.0)
    np.testing.assert_array_equal(layout.numba_views(buf, 3, 2).s_r, [2.0, 3.0, 4.0])
    np.testing.assert_array_equal(layout.views(buf, n=3, s_r=2).s_r, [2.0, 3.0, 4.0])


def test_fingerprint_follows_the_description_and_not_the_process():
    fields = [(n, LAYOUT.shape_of(n)) for n in LAYOUT.names]
    same = BufferLayout("example", fields, dimensions=("k", "m", "B"))
    assert same.fingerprint() == LAYOUT.fingerprint()  # descriptions do not count
    moved = [fields[1], fields[0], *fields[2:]]
    resized = [fields[0], ("xdot", (7,)), *fields[2:]]
    for changed, dimensions in ((moved, ("k", "m", "B")), (resized, ("k", "m", "B")), (fields, ("m", "k", "B"))):
        assert BufferLayout("example", changed, dimensions=dimensions).fingerprint() != LAYOUT.fingerprint()
    assert BufferLayout("other", fields, dimensions=("k", "m", "B")).fingerprint() != LAYOUT.fingerprint()
    code = ("from coop_drake.numerics.buffer_layout import BufferLayout; "
            "print(BufferLayout('example', [('a', ('k', 3))]).fingerprint())")
    runs = {subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                           env={**os.environ, "PYTHONHASHSEED": seed}).stdout for seed in ("1", "2")}
    assert runs == {f"{BufferLayout('example', [('a', ('k', 3))]).fingerprint()}\n"}


def test_a_cached_caller_keeps_an_edited_layout_until_its_cache_is_cleared(tmp_path):
    """What the module docstring warns about, and how a fingerprint compiled into the
    caller's cache detects it: numba keys a cached kernel on its own file only."""
    layout_file = tmp_path / "demo_layout.py"
    kernel_file = tmp_path / "demo_kernel.py"

    def write_layout(order):
        fields = {"a": '("a", ("k",))', "b": '("b", (2,))'}
        layout_file.write_text("from coop_drake.numerics.buffer_layout import BufferLayout\n"
                               f"L = BufferLayout('demo', [{', '.join(fields[f] for f in order)}])\n")

    write_layout("ab")
    kernel_file.write_text(textwrap.dedent("""
        import numba
        from demo_layout import L
        _views = L.numba_views
        _FINGERPRINT = L.fingerprint()

        @numba.njit(cache=True)
        def first_of_b(buf, k):
            return _views(buf, k).b[0]

        @numba.njit(cache=True)
        def cached_fingerprint():
            return _FINGERPRINT
        """))
    run = ("import numpy as np, demo_kernel as d; "
           "print(d.first_of_b(np.arange(5.0), 3), d.cached_fingerprint() == d.L.fingerprint())")

    def first_of_b_and_fresh():
        env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")])}
        out = subprocess.run([sys.executable, "-c", run], capture_output=True, text=True, env=env, cwd=tmp_path)
        assert out.returncode == 0, out.stderr
        return out.stdout.split()

    assert first_of_b_and_fresh() == ["3.0", "True"]  # compiled: b follows a (k = 3)
    assert any(pathlib.Path(tmp_path, "__pycache__").glob("demo_kernel.*.nbi"))
    write_layout("ba")  # now b comes first: b[0] is buf[0]
    assert first_of_b_and_fresh() == ["3.0", "False"]  # the cache is stale, and the fingerprint says so
    stamp = kernel_file.stat().st_mtime + 10
    os.utime(kernel_file, (stamp, stamp))  # touching the kernel's file is not enough (numba hashes its contents)
    assert first_of_b_and_fresh() == ["3.0", "False"]
    for cached in pathlib.Path(tmp_path, "__pycache__").glob("demo_kernel.*.nb[ic]"):
        cached.unlink()  # clearing the caller's cache recompiles it with the layout as it is
    assert first_of_b_and_fresh() == ["0.0", "True"]
    with kernel_file.open("a") as f:  # so does editing the caller's file
        f.write("# edited\n")
    write_layout("ab")
    assert first_of_b_and_fresh() == ["3.0", "True"]
