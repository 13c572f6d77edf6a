"""benchmarks/machine.py: which processor a benchmark file was measured on (docs/control.md,
"Machines")."""

from __future__ import annotations

from .test_quality_bench import load_bench

EPYC = """processor\t: 0
vendor_id\t: AuthenticAMD
model name\t: AMD EPYC
cpu MHz\t\t: 1996.248
flags\t\t: fpu vme sse2 avx fma avx2

processor\t: 1
model name\t: Some Other CPU
cpu MHz\t\t: 3000.000
flags\t\t: fpu
"""


def test_the_first_processor_is_read_from_cpuinfo():
    m = load_bench("machine")
    cpu = m.cpu_from_cpuinfo(EPYC)
    assert cpu == {"cpu_model": "AMD EPYC", "cpu_mhz": 1996.248, "avx2": True, "fma": True}
    no_avx = m.cpu_from_cpuinfo("model name : Old\ncpu MHz : n/a\nflags : fpu sse2\n")
    assert no_avx == {"cpu_model": "Old", "cpu_mhz": None, "avx2": False, "fma": False}
    assert m.cpu_from_cpuinfo("") == {"cpu_model": None, "cpu_mhz": None, "avx2": None,
                                      "fma": None}


def test_a_machine_description_without_calibration_has_no_timings(monkeypatch, tmp_path):
    m = load_bench("machine")
    monkeypatch.setattr(m, "CPUINFO", tmp_path / "missing")  # not Linux: no /proc/cpuinfo
    info = m.machine_info(calibrate=False)
    assert info["cpu_model"] is None and info["cores"] >= 1
    assert "calibration" not in info
    assert "git_commit" in info  # the checkout's commit, or None outside git


def test_the_commit_is_none_outside_a_checkout(monkeypatch, tmp_path):
    m = load_bench("machine")
    monkeypatch.setattr(m, "__file__", str(tmp_path / "machine.py"))  # not inside any git tree
    monkeypatch.setenv("GIT_CEILING_DIRECTORIES", str(tmp_path.parent))
    assert m.git_commit() is None


def test_the_drift_is_the_largest_ratio_over_shared_workloads():
    m = load_bench("machine")
    start = {"python_loop_s": 0.031, "numpy_kernels_s": 0.018, "casadi_sx_vm_s": 0.15}
    later = {"python_loop_s": 0.062, "numpy_kernels_s": 0.009, "casadi_sx_vm_s": 0.15,
             "only_here_s": 9.0}
    assert abs(m.calibration_drift(start, later) - 2.0) < 1e-12  # slower or faster alike
    assert m.calibration_drift(start, start) == 1.0
    assert m.calibration_drift({"a": 1.0}, {"b": 1.0}) != m.calibration_drift({"a": 1.0}, {"b": 1.0})


def test_a_drift_beyond_the_threshold_is_recorded_and_warned(monkeypatch, capsys):
    m = load_bench("machine")
    start = {"python_loop_s": 0.03, "numpy_kernels_s": 0.02, "casadi_sx_vm_s": 0.15}
    monkeypatch.setattr(m, "calibration", lambda: {k: 3 * v for k, v in start.items()})
    info = m.machine_info(at_start=start)
    assert abs(info["calibration_drift"] - 3.0) < 1e-12
    assert "changed 3.00x" in capsys.readouterr().err
    monkeypatch.setattr(m, "calibration", lambda: dict(start))
    assert m.machine_info(at_start=start)["calibration_drift"] == 1.0
    assert capsys.readouterr().err == ""
