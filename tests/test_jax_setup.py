"""calib._jax: float64 only where an entry point asks for it, a clear error where the twin
is traced without it, and the linear recurrence's custom JVP against finite differences
and against JAX's own derivative of the scan."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

jax = pytest.importorskip("jax")
from calib._jax import _scan, enable_x64, linear_recurrence  # noqa: E402

jnp = jax.numpy


def _run_float32(code: str) -> subprocess.CompletedProcess:
    """``code`` in a fresh interpreter where nothing set float64 beforehand."""
    env = {k: v for k, v in os.environ.items() if k != "JAX_ENABLE_X64"}
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )


def test_x64_is_switched_on_by_the_entry_points_not_by_imports():
    """In a fresh interpreter: importing the twin and the fitter leaves float32 on; tracing
    the twin then is a FitError that says what to do; enable_x64 is idempotent; and
    calibrate, run_cohort, fit_subject and subject_task each switch float64 on first (here
    each then refuses its empty input)."""
    res = _run_float32(
        """
        import jax
        import calib._jax, calib.batch, calib.calibrate, calib.cohort, calib.fit
        import calib.integration, calib.layout, calib.objectives, calib.stance, calib.twin
        assert jax.config.jax_enable_x64 is False, 'an import switched x64 on'
        import jax.numpy as jnp
        from pipeline.errors import FitError, GaitcalError
        from calib.stance import butter1, filtfilt
        try:
            filtfilt(*butter1(5.0, 256.0, 'low'), jnp.ones(64), 63)
        except FitError as exc:
            print('refused:', exc)
        else:
            raise AssertionError('the twin ran in float32')
        calib._jax.enable_x64()
        calib._jax.enable_x64()  # idempotent
        assert jax.config.jax_enable_x64 is True
        y = filtfilt(*butter1(5.0, 256.0, 'low'), jnp.ones(64), 63)
        assert y.dtype == jnp.float64, y.dtype

        from calib.calibrate import CalibrationSpec, calibrate
        from calib.cohort import CohortSpec, fit_subject, run_cohort, subject_task
        calls = {
            'calibrate': lambda: calibrate((), CalibrationSpec({'mocap': 1.0})),
            'run_cohort': lambda: run_cohort('/nonexistent/m.csv', CohortSpec(), '/nonexistent/o'),
            'fit_subject': lambda: fit_subject((), CohortSpec()),
            'subject_task': lambda: subject_task('/nonexistent/m.csv', 'S', CohortSpec().to_json()),
        }
        for name, call in calls.items():
            jax.config.update('jax_enable_x64', False)
            try:
                call()
            except GaitcalError:
                pass
            assert jax.config.jax_enable_x64 is True, name
        print('ok')
        """
    )
    assert res.returncode == 0, res.stderr[-3000:]
    lines = res.stdout.strip().splitlines()
    assert lines[-1] == "ok"
    assert lines[0] == (
        "refused: the JAX twin needs float64 and JAX is in float32 here: call"
        " calib._jax.enable_x64() before the first JAX array (or set JAX_ENABLE_X64=1)"
    )


def test_enable_x64_is_idempotent():
    enable_x64()
    enable_x64()
    assert jax.config.jax_enable_x64 is True
    assert jnp.zeros(1).dtype == jnp.float64


@pytest.mark.parametrize("reverse", [False, True])
def test_recurrence_jvp_with_one_tangent_zero_matches_finite_differences(reverse):
    """Tangents on alpha only and on u only: the rule gets JAX's instantiated zeros for the
    other one, and agrees with central differences in float64."""
    rng = np.random.default_rng(7)
    alpha = jnp.asarray(rng.uniform(0.2, 0.95, 40))
    u = jnp.asarray(rng.normal(size=(40, 3)))
    d_alpha = jnp.asarray(rng.normal(size=40))
    d_u = jnp.asarray(rng.normal(size=(40, 3)))
    h = 1e-6
    f = jax.jit(lambda a, x: linear_recurrence(a, x, reverse))
    jvp = jax.jit(lambda a, x, ta, tu: jax.jvp(f, (a, x), (ta, tu))[1])

    for ta, tu in ((d_alpha, jnp.zeros_like(u)), (jnp.zeros_like(alpha), d_u), (d_alpha, d_u)):
        fd = (f(alpha + h * ta, u + h * tu) - f(alpha - h * ta, u - h * tu)) / (2 * h)
        np.testing.assert_allclose(jvp(alpha, u, ta, tu), fd, rtol=1e-7, atol=1e-8)
    # a tangent on u alone (alpha not differentiated at all): linear in u
    _, tangent = jax.jvp(lambda x: f(alpha, x), (u,), (d_u,))
    np.testing.assert_allclose(tangent, f(alpha, d_u), rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("reverse", [False, True])
def test_recurrence_jacobian_equals_jaxs_derivative_of_the_scan(reverse):
    rng = np.random.default_rng(8)
    alpha = jnp.asarray(rng.uniform(-0.9, 0.9, 25))
    u = jnp.asarray(rng.normal(size=25))
    ours = jax.jit(jax.jacfwd(lambda a, x: linear_recurrence(a, x, reverse), argnums=(0, 1)))
    plain = jax.jit(jax.jacfwd(lambda a, x: _scan(a, x, reverse), argnums=(0, 1)))
    ours, plain = ours(alpha, u), plain(alpha, u)
    for a, b in zip(ours, plain, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14)


def test_compiled_functions_are_kept_on_disk_between_processes(tmp_path):
    """enable_x64 switches JAX's persistent compilation cache on, in GAITCAL_JAX_CACHE:
    a function compiled in one process is written there and found by the next (JAX
    counts the hit); GAITCAL_JAX_CACHE=off leaves the cache off."""
    code = """
        import jax, jax.numpy as jnp
        from calib._jax import enable_x64
        enable_x64()
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)
        from jax._src import monitoring
        hits = []
        monitoring.register_event_listener(
            lambda name, **kw: hits.append(name) if "cache_hits" in name else None
        )
        f = jax.jit(lambda x: jnp.sin(x) @ jnp.cos(x).T + 3.0)
        f(jnp.ones((7, 5))).block_until_ready()
        print(jax.config.jax_compilation_cache_dir, len(hits))
    """

    def run(env_value):
        env = {k: v for k, v in os.environ.items() if k != "JAX_COMPILATION_CACHE_DIR"}
        env["GAITCAL_JAX_CACHE"] = env_value
        res = subprocess.run(
            [sys.executable, "-c", textwrap.dedent(code)],
            capture_output=True,
            text=True,
            timeout=300,
            env=env,
        )
        assert res.returncode == 0, res.stderr
        return res.stdout.split()

    folder = tmp_path / "cache"
    first = run(str(folder))
    assert first == [str(folder), "0"]
    assert any(folder.iterdir())  # the compiled function was written
    again = run(str(folder))  # and loaded by the next process
    assert again[0] == str(folder) and int(again[1]) >= 1
    assert run("off")[0] == "None"


def test_the_cache_folder_follows_the_environment(monkeypatch, tmp_path):
    from calib._jax import compilation_cache_dir

    monkeypatch.delenv("GAITCAL_JAX_CACHE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert compilation_cache_dir() == tmp_path / "gaitcal" / "jax"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert compilation_cache_dir() == tmp_path / "home" / ".cache" / "gaitcal" / "jax"
    monkeypatch.setenv("GAITCAL_JAX_CACHE", "~/c")
    assert compilation_cache_dir() == tmp_path / "home" / "c"
    monkeypatch.setenv("GAITCAL_JAX_CACHE", "OFF")
    assert compilation_cache_dir() is None


def test_a_jacobian_compiled_ahead_is_the_one_the_fit_then_calls():
    """calib.residual.jacobian_ahead: the Jacobian compiles in a background thread, once
    per residual and argument shapes; the fit's later call of it (at other values) does
    no compile of its own; new shapes are a new compile; and a failure in the background
    is raised where the fit waits for it (wait_jacobian)."""
    from jax import monitoring

    from calib.residual import compiled, jacobian_ahead, wait_jacobian

    def residual(u, args):
        (w,) = args
        return jnp.sin(u) * w

    args = (jnp.arange(1.0, 4.0),)
    fut = jacobian_ahead(residual, jnp.zeros(3), args)
    assert jacobian_ahead(residual, jnp.ones(3), args) is fut  # once per shapes
    wait_jacobian(residual, args)
    assert fut.done()
    compiles = []
    u = jnp.asarray(np.full(3, 0.5))  # made before listening: making it compiles too
    wider = (jnp.arange(1.0, 5.0),)
    u_wider = jnp.zeros(4)

    def listen(name, *_a, **_k):
        if "backend_compile" in name:
            compiles.append(name)

    monitoring.register_event_duration_secs_listener(listen)
    try:
        _, jacobian = compiled(residual)
        J = np.asarray(jacobian(u, args))
        assert not compiles, compiles
        assert jacobian_ahead(residual, u_wider, wider) is not fut
        wait_jacobian(residual, wider)
        assert compiles  # the new shapes compiled (in the background)
    finally:
        monitoring.unregister_event_duration_listener(listen)
    np.testing.assert_allclose(J, np.diag(np.cos(0.5) * np.arange(1.0, 4.0)), rtol=1e-12)

    def broken(u, args):
        raise ValueError("no residual here")

    jacobian_ahead(broken, jnp.zeros(3), args)
    with pytest.raises(ValueError, match="no residual here"):
        wait_jacobian(broken, args)
