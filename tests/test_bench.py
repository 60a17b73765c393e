from nftsm.scenario.schema import load_scenario
from nftsm.studies.bench import machine, single_run


def test_machine_description_names_cpu_and_cores():
    m = machine()
    assert m["cores"] >= 1 and m["numba_threads"] >= 1 and m["cpu"]


def test_single_run_benchmark_reports_time_and_rate():
    report = single_run(repeat=1, peers=False)
    assert report["steps"] == load_scenario("paper-sine").simulation.n_steps
    assert report["first_call_s"] > 0 and report["nftsm_ms"] > 0
    assert "solve_ivp_ms" not in report and "python_control_ms" not in report  # peers=False skips them


def test_batch_benchmark_reports_kernel_and_end_to_end_rates_per_size():
    from nftsm.studies.bench import batch_throughput

    report = batch_throughput(sizes=(1, 3), duration=0.05)
    assert set(report["kernel_robot_steps_per_s"]) == {"1", "3"} == set(report["end_to_end_robot_steps_per_s"])
    assert report["threads"] >= 1
    for table in ("kernel_robot_steps_per_s", "kernel_robot_steps_per_s_per_core", "end_to_end_robot_steps_per_s"):
        assert all(0 < rate < float("inf") for rate in report[table].values()), table
