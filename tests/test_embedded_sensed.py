"""export-controller of a sensed scenario: nftsm_controller_step_measured takes the raw measurement.

Each case closes a sensed loop in Python (the scenario's sensors on the plant, read by
Controller.step_measured), exports the scenario for the host, links the object into a shared
library, and replays the recorded raw measurements through it with ctypes: every command must
equal Controller.step_measured's bit for bit (== on the float64 bits), with status 0 at every
sample. The estimation is one compiled function (nftsm.sensing.estimation.estimation_update) that
both run; these tests check that the C object computes it as the Python path does. The AArch64
object runs the same replay under qemu-aarch64 (tests/embedded/replay_measured.c); Cortex-M objects
are linked with newlib. A test whose toolchain is absent is skipped, naming the Debian package.
"""

import ctypes
import math
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from nftsm import Controller, ScenarioError
from nftsm.embedded.compile import STEP_MEASURED, compile_controller
from nftsm.embedded.export import export_controller
from nftsm.embedded.targets import PUBLIC, PUBLIC_SENSED, TARGETS
from nftsm.scenario.schema import load_scenario
from nftsm.sensing.estimation import S_THETA, S_V, S_W, S_X, S_Y, STATUS_TIME_NOT_INCREASING
from nftsm.sensing.sensors import RAW_FIELDS, TICKS_1
from nftsm.simulation.loop import SampledLoop
from nftsm.simulation.sensed import SensedPlant

HERE = Path(__file__).resolve().parent
SAMPLES = 3000  # 3 s at 1 kHz
SAMPLED = {"simulation.control": "sampled", "simulation.duration": SAMPLES / 1000.0}
LIBM = {"atan2", "cos", "exp", "fma", "fmod", "pow", "sin", "sincos", "sqrt", "trunc", "memcpy", "memset"}
AEABI = re.compile(r"__aeabi_(d(add|sub|mul|div|cmp(eq|ge|gt|lt|le|un))|d2lz|l2d|d2iz|i2d|memcpy8|memclr8|memcpy|memclr)$")
ALL = ["encoders", "gyro", "external_pose"]
CASES = {
    "encoders-none": {"sensor.kind": "encoders"},
    "encoders-levant": {"sensor.kind": "encoders", "observer.kind": "levant", "observer.levant.lipschitz": 5.0},
    "encoders-eso": {"sensor.kind": "encoders", "observer.kind": "eso", "observer.eso.bandwidth": 50.0},
    "encoders-high_gain": {"sensor.kind": "encoders", "observer.kind": "high_gain", "observer.high_gain.epsilon": 0.02},
    "encoders-kalman": {"sensor.kind": "encoders", "observer.kind": "kalman", "observer.kalman.model": "constant_acceleration"},
    "encoders-200Hz-calibration": {"sensor.kind": "encoders", "sensor.encoders.rate": 200.0, "sensor.encoders.tick_noise": 0.3,
                                   "sensor.encoders.radius_error": 0.02, "sensor.encoders.axle_error": -0.01,
                                   "observer.kind": "levant"},
    "encoders-gyro-external_pose": {"sensor.kind": ALL, "sensor.gyro.noise_density": 1e-3, "sensor.gyro.bias": 0.01,
                                    "sensor.external_pose.rate": 20.0, "sensor.external_pose.latency": 0.05,
                                    "sensor.external_pose.position_std": 1e-3, "sensor.external_pose.heading_std": 1e-3},
    "encoders-gyro-external_pose-unicycle": {"sensor.kind": ALL, "observer.kind": "kalman", "observer.kalman.model": "unicycle"},
    "external_pose-levant": {"sensor.kind": "external_pose", "sensor.external_pose.rate": 100.0, "observer.kind": "levant"},
}


def _library(folder):
    """The exported object in ``folder`` linked into a shared library, loaded with its entries' C types."""
    if shutil.which("gcc") is None:
        pytest.skip("gcc not found: install Debian's gcc (.ci/run does)")
    library = folder / "libnftsm_controller.so"
    subprocess.run(["gcc", "-shared", "-o", str(library), str(folder / "nftsm_controller.o"), "-lm"], check=True,
                   capture_output=True, text=True)
    c = ctypes.CDLL(str(library))
    double_p = ctypes.POINTER(ctypes.c_double)
    c.nftsm_controller_init.argtypes = [ctypes.c_void_p]
    c.nftsm_controller_init.restype = None
    c.nftsm_controller_size.restype = ctypes.c_size_t
    c.nftsm_controller_singular.argtypes = [ctypes.c_void_p]
    c.nftsm_controller_singular.restype = ctypes.c_int
    c.nftsm_controller_step_measured.argtypes = [ctypes.c_void_p, ctypes.c_double, double_p, double_p]
    c.nftsm_controller_step_measured.restype = ctypes.c_int
    return c


class CController:
    """One exported controller in memory of its own, stepped through ctypes."""

    def __init__(self, library):
        self.c = library
        self.memory = (ctypes.c_double * (library.nftsm_controller_size() // 8))()
        self.command = (ctypes.c_double * 2)()
        library.nftsm_controller_init(self.memory)

    def step_measured(self, t, raw):
        values = np.ascontiguousarray(raw, dtype=np.float64)
        status = self.c.nftsm_controller_step_measured(self.memory, float(t), values.ctypes.data_as(ctypes.POINTER(ctypes.c_double)),
                                                       self.command)
        return status, np.array(self.command[:])

    def estimate(self, values):
        """The estimation's estimate ``(x, y, theta, v, w)`` from the end of the memory (``values`` long)."""
        state = np.frombuffer(self.memory, dtype=np.float64)[-values:]
        return state[[S_X, S_Y, S_THETA, S_V, S_W]]


def _sensed_loop(scenario):
    """Raw measurements ``(t, raw)`` of a closed loop of Controller.step_measured around the sensed plant, and its commands."""
    controller = Controller(scenario)
    records, commands = SampledLoop(SensedPlant.from_scenario(scenario), scenario.simulation.sample_time).run(
        controller.step_measured, SAMPLES)
    return records, commands


@pytest.mark.slow
@pytest.mark.parametrize("case", list(CASES))
def test_step_measured_of_the_host_object_is_controller_step_measured_bit_for_bit(tmp_path, case):
    scenario = load_scenario("turtlebot3-sine" if "high_gain" in case else "paper-sine", {**SAMPLED, **CASES[case]})
    records, expected = _sensed_loop(scenario)
    assert records.shape == (SAMPLES, 1 + len(RAW_FIELDS))
    assert np.any(np.isnan(records[:, 1:])) and np.all(np.isfinite(expected))
    exported = export_controller(scenario, "host", tmp_path)
    c = CController(_library(tmp_path))
    statuses, commands = zip(*(c.step_measured(row[0], row[1:]) for row in records), strict=True)
    commands = np.array(commands)
    assert set(statuses) == {0} and c.c.nftsm_controller_singular(c.memory) == 0
    assert np.array_equal(commands.view(np.int64), expected.view(np.int64))  # 3000 commands, bit for bit
    defined = set(re.findall(r"^[0-9a-f]+ T (\S+)$", subprocess.run(["nm", str(exported.object)], capture_output=True,
                                                                          text=True, check=True).stdout, re.M))
    assert defined == set(PUBLIC_SENSED)
    assert set(exported.undefined) <= LIBM, exported.undefined  # no numba runtime (numba_gamma, random state), no Python


@pytest.mark.slow
def test_the_estimate_in_the_c_memory_is_controller_estimate(tmp_path):
    """Hand-computed ticks of a robot driving a circle at constant wheel speeds, with fixes every 10
    samples: after every sample the C controller's estimate (the end of its memory) equals
    Controller.estimate, and a reading whose time does not increase is refused by both, changing nothing."""
    scenario = load_scenario("paper-sine", {**SAMPLED, "sensor.kind": ["encoders", "external_pose"], "observer.kind": "levant",
                                            "sensor.external_pose.rate": 100.0, "sensor.external_pose.latency": 0.004})
    compiled = compile_controller(scenario)
    export_controller(scenario, "host", tmp_path, compiled=compiled)
    c = CController(_library(tmp_path))
    python = Controller(scenario)
    for k in range(1000):
        t = k * 1e-3
        raw = np.full(len(RAW_FIELDS), math.nan)
        raw[TICKS_1], raw[TICKS_1 + 1] = math.floor(4096 * 0.9 * t), math.floor(4096 * 0.7 * t)
        if k % 10 == 4:  # the pose of 4 ms ago, wrapped past pi now and then
            raw[3:7] = 0.01 * k, -0.002 * k, (0.05 * k) % (2 * math.pi) - math.pi, t - 0.004
        status, command = c.step_measured(t, raw)
        assert status == 0 and np.array_equal(command, python.step_measured(t, raw))
        pose, speeds = python.estimate
        assert np.array_equal(c.estimate(compiled.estimation_values), np.concatenate((pose, speeds)))
    before = bytes(c.memory)
    status, _ = c.step_measured(t, raw)  # the same time again
    assert status == STATUS_TIME_NOT_INCREASING and bytes(c.memory) == before
    with pytest.raises(ScenarioError, match="times must increase: a reading at t = 0.999 after one at t = 0.999"):
        python.step_measured(t, raw)
    raw[3:7] = math.nan
    assert np.array_equal(c.step_measured(1.0, raw)[1], python.step_measured(1.0, raw))  # both go on as if it never came


def test_the_header_of_a_sensed_export_has_the_raw_layout_and_compiles(tmp_path):
    if shutil.which("gcc") is None:
        pytest.skip("gcc not found: install Debian's gcc (.ci/run does)")
    scenario = load_scenario("paper-sine", {"simulation.control": "sampled", "sensor.kind": ["encoders", "gyro"]})
    export_controller(scenario, "host", tmp_path)
    header = (tmp_path / "nftsm_controller.h").read_text()
    assert "#define NFTSM_SENSED 1" in header and f"#define NFTSM_RAW_SIZE {len(RAW_FIELDS)}" in header
    assert [int(i) for i in re.findall(r"#define NFTSM_RAW_(?:TICKS_1|TICKS_2|GYRO|X|Y|THETA|POSE_STAMP) (\d)", header)] == list(
        range(len(RAW_FIELDS)))
    assert "This scenario reads ticks_1, ticks_2, gyro;" in header
    assert f"int {STEP_MEASURED}(nftsm_controller *c, double t, const double raw[NFTSM_RAW_SIZE]," in header
    source = tmp_path / "use.c"
    source.write_text('#include <math.h>\n#include "nftsm_controller.h"\nint main(void) { static nftsm_controller_storage s; '
                      "nftsm_controller *c = (nftsm_controller *)&s; double raw[NFTSM_RAW_SIZE], u[2]; nftsm_controller_init(c); "
                      "for (int i = 0; i < NFTSM_RAW_SIZE; i++) raw[i] = NAN; raw[NFTSM_RAW_TICKS_1] = raw[NFTSM_RAW_TICKS_2] = 0; "
                      "raw[NFTSM_RAW_GYRO] = 0.1; return nftsm_controller_step_measured(c, 0.0, raw, u) != NFTSM_STATUS_OK; }\n")
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Werror", f"-I{tmp_path}", str(source), str(tmp_path / "nftsm_controller.o"),
                    "-lm", "-o", str(tmp_path / "use")], check=True, capture_output=True, text=True)
    subprocess.run([str(tmp_path / "use")], check=True)
    ideal = load_scenario("paper-sine", {"simulation.control": "sampled"})
    export_controller(ideal, "host", tmp_path / "ideal")
    assert "#define NFTSM_SENSED 0" in (tmp_path / "ideal" / "nftsm_controller.h").read_text()
    assert STEP_MEASURED not in (tmp_path / "ideal" / "nftsm_controller.h").read_text() and STEP_MEASURED not in PUBLIC


def test_a_sensed_scenario_is_refused_in_single_precision(tmp_path):
    scenario = load_scenario("paper-sine", {"simulation.control": "sampled", "sensor.kind": "encoders"})
    with pytest.raises(ScenarioError, match=r"precision='single' with sensor.kind=\['encoders'\]: the estimation of a sensed "
                                            r"scenario \(odometry, observer\) is exported in double precision only"):
        export_controller(scenario, "host", tmp_path, precision="single")
    assert not (tmp_path / "nftsm_controller.o").exists()


def _replay_measured(folder, records, build, run):
    """Commands and statuses of tests/embedded/replay_measured.c built with ``build`` and run with ``run``."""
    (folder / "in.bin").write_bytes(np.ascontiguousarray(records, dtype=np.float64).tobytes())
    subprocess.run([*build, "-O2", f"-I{folder}", str(HERE / "embedded" / "replay_measured.c"), str(folder / "nftsm_controller.o"),
                    "-lm", "-o", str(folder / "replay_measured")], check=True, capture_output=True, text=True)
    subprocess.run([*run, str(folder / "replay_measured"), str(folder / "in.bin"), str(folder / "out.bin")], check=True,
                   capture_output=True, text=True, timeout=600)
    raw = (folder / "out.bin").read_bytes()
    size = records.shape[0] * 2 * 8
    return np.frombuffer(raw[:size], dtype=np.float64).reshape(-1, 2), np.frombuffer(raw[size:], dtype=np.intc)


@pytest.mark.slow
@pytest.mark.parametrize("case", ["encoders-levant", "encoders-gyro-external_pose-unicycle"])
def test_step_measured_of_the_aarch64_object_under_qemu_is_bit_for_bit(tmp_path, case):
    for tool, package in (("aarch64-linux-gnu-gcc", "gcc-aarch64-linux-gnu"), ("qemu-aarch64", "qemu-user")):
        if shutil.which(tool) is None:
            pytest.skip(f"{tool} not found: install Debian's {package} (.ci/run does)")
    scenario = load_scenario("paper-sine", {**SAMPLED, **CASES[case]})
    records, expected = _sensed_loop(scenario)
    export_controller(scenario, "aarch64", tmp_path)
    commands, statuses = _replay_measured(tmp_path, records, ["aarch64-linux-gnu-gcc", "-static"], ["qemu-aarch64"])
    assert np.all(statuses == 0)
    assert np.array_equal(commands.view(np.int64), expected.view(np.int64))  # glibc's libm on both: 0 ulp


@pytest.mark.parametrize("target", ["cortex-m4", "cortex-m7"])
def test_a_sensed_cortex_m_object_links_with_newlib(tmp_path, target):
    if shutil.which("arm-none-eabi-gcc") is None:
        pytest.skip("arm-none-eabi-gcc not found: install Debian's gcc-arm-none-eabi (.ci/run does)")
    libm = subprocess.run(["arm-none-eabi-gcc", "-print-file-name=libm.a"], capture_output=True, text=True).stdout.strip()
    if not Path(libm).is_absolute():
        pytest.skip("newlib's libm not found: install Debian's libnewlib-arm-none-eabi")
    scenario = load_scenario("paper-sine", {"simulation.control": "sampled", **CASES["encoders-gyro-external_pose-unicycle"]})
    exported = export_controller(scenario, target, tmp_path)
    built = subprocess.run(["arm-none-eabi-gcc", *TARGETS[target].cflags, "-O2", f"-I{tmp_path}", str(HERE / "embedded" / "cortex_image.c"),
                            str(exported.object), "--specs=nosys.specs", "-lm", "-o", str(tmp_path / "image.elf")],
                           capture_output=True, text=True)
    assert built.returncode == 0, built.stderr  # step_measured's references resolved too: the whole object is linked
    undefined = set(exported.undefined)
    assert all(name in LIBM or AEABI.match(name) for name in undefined), undefined


def test_the_docs_show_the_header_the_documented_command_writes(tmp_path):
    """docs/embedded.md's excerpt of a sensed header is what its export-controller command writes."""
    from click.testing import CliRunner

    from nftsm.cli.main import main

    page = (HERE.parent / "docs" / "embedded.md").read_text()
    section = page[page.index("## Raw measurements: a sensed scenario"):]
    command = re.search(r"```bash\n(nftsm export-controller [^\n]+)\n```", section).group(1)
    excerpt = re.search(r"```\n(#define NFTSM_SENSED 1\n.*?)```", section, re.S).group(1)
    arguments = command.split()[1:]
    arguments[arguments.index("--out") + 1] = str(tmp_path)
    done = CliRunner().invoke(main, arguments)
    assert done.exit_code == 0, done.output
    assert excerpt in (tmp_path / "nftsm_controller.h").read_text()
