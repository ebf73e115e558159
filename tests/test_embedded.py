"""Exports that drop into embedded builds: the CMake project (stand-alone, add_subdirectory,
a cross toolchain, a Zephyr module) and the Arduino / PlatformIO library with an example
sketch that scales each input as the task does. Every build here runs the real tool; a
missing tool skips with the packages to install (CI installs them: .ci/run)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import wnchl
from wnchl.cli import main
from wnchl.export import export_arduino, export_policy, to_cmodel
from wnchl.targets.boards import board_fit
from wnchl.tasks.signals import evaluate


def _need(tool: str, packages: str) -> str:
    path = shutil.which(tool)
    if path is None:
        msg = f"needs {tool}: apt-get install {packages}"
        if os.environ.get("WNCHL_REQUIRE_TOOLCHAINS") == "1":  # set by .ci/run
            pytest.fail(f"toolchain required in CI: {msg}")
        pytest.skip(msg)
    return path


def _policy(model: str = "wnchl", sizes=(4, 6, 3), seed: int = 0, **kw) -> wnchl.Policy:
    net = wnchl.nets.Net(sizes)
    rows = net.n_synapses if model == "hl" else net.n_neurons
    rules = np.random.default_rng(seed).uniform(-1, 1, (rows, 5))
    return wnchl.make_policy(model, sizes, rules, mw=2 if model == "wnchl" else None, **kw)


def _run(cmd: list[str], cwd: Path | None = None) -> str:
    res = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    assert res.returncode == 0, f"{' '.join(cmd)}\n{res.stdout}\n{res.stderr}"
    return res.stdout


def _cmake(src: Path, build: Path, *extra: str) -> None:
    _run(["cmake", "-S", str(src), "-B", str(build), *extra])
    _run(["cmake", "--build", str(build)])


# -------------------------------------------------------------------------- CMake


def test_every_export_is_a_cmake_library_that_builds_as_shipped(tmp_path: Path) -> None:
    _need("cmake", "cmake")
    res = export_policy(_policy(), tmp_path / "exp", name="ctl", measure=False)
    assert {"CMakeLists.txt", "zephyr/module.yml", "zephyr/Kconfig"} <= {
        str(p.relative_to(tmp_path / "exp")) for p in res.paths
    }
    _cmake(tmp_path / "exp", tmp_path / "build")  # exactly the README's two commands
    lib = tmp_path / "build" / "libctl.a"
    assert lib.exists()
    symbols = _run(["nm", str(lib)])
    assert " T ctl_step" in symbols and " T ctl_init" in symbols


APP = r"""
#include <stdio.h>
#include "ctl.h"

int main(void)
{
    static ctl_state_t state;
    float obs[CTL_N_IN], act[CTL_N_OUT];
    int t, i;
    ctl_init(&state);
    for (t = 0; t < 50; ++t) {
        for (i = 0; i < (int)CTL_N_IN; ++i) obs[i] = (float)((t * 7 + i * 3) % 11) / 5.0f - 1.0f;
        ctl_step(&state, obs, act);
        for (i = 0; i < (int)CTL_N_OUT; ++i) printf("%.9g ", (double)act[i]);
        printf("\n");
    }
    return 0;
}
"""


def _app_observations(n_in: int) -> np.ndarray:
    t, i = np.meshgrid(np.arange(50), np.arange(n_in), indexing="ij")
    return (((t * 7 + i * 3) % 11) / np.float32(5.0) - 1.0).astype(np.float32)


def test_add_subdirectory_links_the_controller_into_an_application(tmp_path: Path) -> None:
    _need("cmake", "cmake")
    pol = _policy("nchl", sizes=(5, 7, 2), seed=3)
    export_policy(pol, tmp_path / "third_party" / "ctl", name="ctl", measure=False)
    (tmp_path / "main.c").write_text(APP)
    (tmp_path / "CMakeLists.txt").write_text(
        "cmake_minimum_required(VERSION 3.13)\nproject(app C)\n"
        "add_subdirectory(third_party/ctl)\n"
        "add_executable(app main.c)\ntarget_link_libraries(app PRIVATE wnchl::ctl)\n"
    )
    _cmake(tmp_path, tmp_path / "build")
    out = _run([str(tmp_path / "build" / "app")])
    got = np.array([[float(v) for v in line.split()] for line in out.splitlines()])
    ctrl = pol.controller(np.float32)
    ctrl.reset()
    want = np.array([ctrl.step(o) for o in _app_observations(5)])
    np.testing.assert_allclose(got, want, atol=2e-6)  # float32, sums in another order


ZEPHYR_STUB = r"""
# The Zephyr CMake extension calls a module's CMakeLists.txt uses (the real ones live in
# zephyr/cmake/modules/extensions.cmake): enough to build the module the way Zephyr does.
cmake_minimum_required(VERSION 3.13)
project(zephyr_app C)
set(ZEPHYR_CURRENT_LIBRARY "")
add_library(zephyr_interface INTERFACE)
macro(zephyr_library_named name)
  set(ZEPHYR_CURRENT_LIBRARY ${name})
  add_library(${name} STATIC "")
  target_link_libraries(${name} PUBLIC zephyr_interface)
endmacro()
function(zephyr_library_sources)
  target_sources(${ZEPHYR_CURRENT_LIBRARY} PRIVATE ${ARGN})
endfunction()
function(zephyr_library_compile_options)
  target_compile_options(${ZEPHYR_CURRENT_LIBRARY} PRIVATE ${ARGN})
endfunction()
function(zephyr_include_directories)
  target_include_directories(zephyr_interface INTERFACE ${ARGN})
endfunction()
set(CONFIG_WNCHL_CTL @CONFIG@)
add_subdirectory(module)
add_executable(app main.c)
target_link_libraries(app PRIVATE zephyr_interface)
if(TARGET ctl)
  target_link_libraries(app PRIVATE ctl m)
endif()
"""


def test_the_export_is_a_zephyr_module(tmp_path: Path) -> None:
    _need("cmake", "cmake")
    pol = _policy("nchl", sizes=(5, 7, 2), seed=3)
    export_policy(pol, tmp_path / "module", name="ctl", measure=False)
    meta = (tmp_path / "module" / "zephyr" / "module.yml").read_text()
    try:
        import yaml

        data = yaml.safe_load(meta)
    except ImportError:  # the structure, without a YAML parser
        data = {"build": {"cmake": ".", "kconfig": "zephyr/Kconfig"}} if "cmake: ." in meta else {}
    assert data["build"]["cmake"] == "."  # the module root holds the CMakeLists.txt
    kconfig = tmp_path / "module" / data["build"]["kconfig"]
    assert "config WNCHL_CTL\n\tbool" in kconfig.read_text()
    (tmp_path / "main.c").write_text(APP)
    (tmp_path / "CMakeLists.txt").write_text(ZEPHYR_STUB.replace("@CONFIG@", "y"))
    _cmake(tmp_path, tmp_path / "build")
    out = _run([str(tmp_path / "build" / "app")])
    ctrl = pol.controller(np.float32)
    ctrl.reset()
    want = np.array([ctrl.step(o) for o in _app_observations(5)])
    got = np.array([[float(v) for v in line.split()] for line in out.splitlines()])
    np.testing.assert_allclose(got, want, atol=2e-6)
    # CONFIG_WNCHL_CTL=n: the module adds no library
    (tmp_path / "CMakeLists.txt").write_text(ZEPHYR_STUB.replace("@CONFIG@", "n"))
    _run(["cmake", "-S", str(tmp_path), "-B", str(tmp_path / "off")])
    off = ["cmake", "--build", str(tmp_path / "off"), "--target", "ctl"]
    assert subprocess.run(off, capture_output=True).returncode != 0


@pytest.mark.toolchain
def test_the_cmake_project_cross_compiles_with_a_toolchain_file(tmp_path: Path) -> None:
    _need("cmake", "cmake")
    _need("arm-none-eabi-gcc", "gcc-arm-none-eabi libnewlib-arm-none-eabi")
    export_policy(_policy(), tmp_path / "exp", name="ctl", measure=False)
    tc = tmp_path / "arm.cmake"
    tc.write_text(
        "set(CMAKE_SYSTEM_NAME Generic)\nset(CMAKE_SYSTEM_PROCESSOR arm)\n"
        "set(CMAKE_C_COMPILER arm-none-eabi-gcc)\n"
        'set(CMAKE_C_FLAGS_INIT "-mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard")\n'
        "set(CMAKE_TRY_COMPILE_TARGET_TYPE STATIC_LIBRARY)\n"
    )
    _cmake(tmp_path / "exp", tmp_path / "build", f"-DCMAKE_TOOLCHAIN_FILE={tc}")
    head = _run(["arm-none-eabi-objdump", "-f", str(tmp_path / "build" / "libctl.a")])
    assert "elf32-littlearm" in head


# ------------------------------------------------------------------------ Arduino


ARDUINO_STUB = r"""
#ifndef ARDUINO_STUB_H
#define ARDUINO_STUB_H
/* Just enough of the Arduino core's API to compile an example sketch. */
struct SerialStub {
    void begin(unsigned long) {}
    void print(float) {}
    void print(char) {}
    void print(unsigned long) {}
    void println(int) {}
};
extern SerialStub Serial;
unsigned long micros(void);
void delay(unsigned long);
#endif
"""

AVR_MAIN = r"""
#include "Arduino.h"
SerialStub Serial;
unsigned long micros(void) { return 0ul; }
void delay(unsigned long) {}
void setup();
void loop();
int main() { setup(); for (int i = 0; i < 3; ++i) loop(); return 0; }
"""

# On the host: the sketch itself, included, so its static functions can be called.
HOST_MAIN = r"""
#include <stdio.h>
#include "Arduino.h"
SerialStub Serial;
unsigned long micros(void) { return 0ul; }
void delay(unsigned long) {}
#include "sketch.cpp"
int main()
{
    setup();
    read_observations();
    for (unsigned i = 0; i < sizeof obs / sizeof obs[0]; ++i) printf("%.9g\n", (double)obs[i]);
    loop();
    return 0;
}
"""


def _library_files(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.is_file())


def test_arduino_library_is_complete_and_describes_the_task(tmp_path: Path) -> None:
    task = wnchl.make_task("vsr-biped-high")
    pol = _policy("wnchl", sizes=task.sizes, eta=0.1, task=task.name)
    cm = to_cmodel(pol, name="biped")
    paths = export_arduino(cm, tmp_path, task=task)
    root = tmp_path / "biped"
    assert (
        sorted(str(p.relative_to(root)) for p in paths)
        == _library_files(root)
        == [
            "README.md",
            "examples/biped/biped.ino",
            "keywords.txt",
            "library.json",
            "library.properties",
            "src/biped.c",
            "src/biped.h",
            "src/wnchl_kernel_float.h",
            "src/wnchl_math.h",
        ]
    )
    props = dict(
        line.split("=", 1) for line in (root / "library.properties").read_text().splitlines()
    )
    assert props["name"] == "biped" and props["architectures"] == "*"
    assert props["includes"] == "biped.h" and props["version"] == wnchl.__version__
    manifest = json.loads((root / "library.json").read_text())
    assert manifest["name"] == "biped" and manifest["frameworks"] == "arduino"
    assert manifest["examples"][0]["files"] == ["biped.ino"]
    assert len(manifest["description"]) <= 255  # the PlatformIO registry's limit
    kw = dict(
        line.split("\t")
        for line in (root / "keywords.txt").read_text().splitlines()
        if line and not line.startswith("#")
    )
    assert kw["biped_step"] == "KEYWORD2" and kw["biped_state_t"] == "KEYWORD1"
    ino = (root / "examples/biped/biped.ino").read_text()
    inputs, outputs = task.signals()
    readme = (root / "README.md").read_text()
    for i, s in enumerate(inputs):  # one documented, scaled line per input, in order
        assert f"x = read_sensor({i});\n    obs[{i}] = " in ino
        assert f"| {i} | {s.name} |" in readme
    for j, s in enumerate(outputs):
        assert f"write_actuator({j}, " in ino and f"| {j} | {s.name} |" in readme
    assert "0.5f + 0.5f * tanhf(4.0f * (x - 1.0f))" in ino  # the area sensor's scaling
    assert "obs[i] = 0.0f" not in ino  # no more zeros


def test_arduino_sketch_scales_each_input_as_the_task_does(tmp_path: Path) -> None:
    """The sketch's C, run on the host, gives what the task's Python scaling gives."""
    _need("g++", "g++")
    for name in ("ant-medium", "vsr-worm-high"):
        task = wnchl.make_task(name)
        pol = _policy("wnchl", sizes=task.sizes, eta=task.fixed_eta, task=name)
        stem = name.replace("-", "_")
        export_arduino(to_cmodel(pol, name=stem), tmp_path, task=task)
        root, work = tmp_path / stem, tmp_path / f"host_{stem}"
        work.mkdir()
        for f in (root / "src").iterdir():
            shutil.copy(f, work / f.name)
        shutil.copy(root / "examples" / stem / f"{stem}.ino", work / "sketch.cpp")
        (work / "Arduino.h").write_text(ARDUINO_STUB)
        (work / "main.cpp").write_text(HOST_MAIN)
        _run(["gcc", "-std=c99", "-O1", "-c", f"{stem}.c"], cwd=work)
        _run(["g++", "-O1", "-Wall", "-Wextra", "-Werror", "-I.", "-c", "main.cpp"], cwd=work)
        _run(["g++", "main.o", f"{stem}.o", "-o", "sketch", "-lm"], cwd=work)
        got = np.array([float(v) for v in _run([str(work / "sketch")], cwd=work).split()])
        inputs, _ = task.signals()
        want = np.array([np.clip(evaluate(s.scale, s.neutral), s.low, s.high) for s in inputs])
        np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-6)


@pytest.mark.toolchain
def test_arduino_example_compiles_with_avr_gpp_against_the_library(tmp_path: Path) -> None:
    _need("avr-g++", "gcc-avr avr-libc")
    task = wnchl.make_task("ant-medium")
    pol = _policy("wnchl", sizes=task.sizes, task=task.name)
    cm = to_cmodel(pol, name="ant", activation_dtype="int8")
    export_arduino(cm, tmp_path, task=task)
    root, work = tmp_path / "ant", tmp_path / "build"
    work.mkdir()
    for f in (root / "src").iterdir():
        shutil.copy(f, work / f.name)
    (work / "sketch.cpp").write_text(
        '#include "Arduino.h"\n' + (root / "examples/ant/ant.ino").read_text()
    )
    (work / "Arduino.h").write_text(ARDUINO_STUB)
    (work / "main.cpp").write_text(AVR_MAIN)
    mcu = "-mmcu=atmega328p"
    for cmd in (
        ["avr-gcc", mcu, "-Os", "-std=c99", "-Wall", "-Wextra", "-Werror", "-c", "ant.c"],
        ["avr-g++", mcu, "-Os", "-Wall", "-Wextra", "-Werror", "-I.", "-c", "sketch.cpp"],
        ["avr-g++", mcu, "-Os", "-I.", "-c", "main.cpp"],
        ["avr-g++", mcu, "ant.o", "sketch.o", "main.o", "-o", "sketch.elf", "-lm"],
    ):
        _run(cmd, cwd=work)
    size = _run(["avr-size", "-A", str(work / "sketch.elf")])
    assert ".text" in size


# --------------------------------------------------------------- fit and toolchains


def test_arduino_board_check_warns_when_the_state_does_not_fit(tmp_path: Path, capsys) -> None:
    task = wnchl.make_task("ant-medium")
    pol = _policy("wnchl", sizes=task.sizes, task=task.name)
    path = pol.save(tmp_path / "ant.policy")
    base = ["export", str(path), "--name", "ant", "--no-measure"]
    assert main([*base, "--out", str(tmp_path / "a"), "--arduino"]) == 0  # a warning only
    err = capsys.readouterr().err
    want = board_fit(to_cmodel(pol, name="ant"), "uno").state_bytes
    assert (
        f"warning: ant does not fit the Arduino Uno (atmega328p): its state needs {want} B" in err
    )
    assert "--activation-dtype int8" in err and (tmp_path / "a" / "ant" / "library.json").exists()
    assert (
        main([*base, "--out", str(tmp_path / "b"), "--arduino", "--activation-dtype", "int8"]) == 0
    )
    cap = capsys.readouterr()
    assert "warning" not in cap.err and "Arduino Uno (atmega328p): state" in cap.out
    assert ": fits" in cap.out
    assert main([*base, "--out", str(tmp_path / "c"), "--arduino", "mega"]) == 0
    assert "Arduino Mega 2560 (atmega2560): state" in capsys.readouterr().out


@pytest.mark.toolchain
@pytest.mark.parametrize("adt", ["float", "int8"])
def test_board_check_state_equals_the_state_the_avr_toolchain_measures(adt: str) -> None:
    from test_targets import need

    from wnchl import targets as T

    tg = need("atmega2560")
    task = wnchl.make_task("vsr-biped-high")
    cm = to_cmodel(_policy("wnchl", sizes=task.sizes, eta=0.1), name="b", activation_dtype=adt)
    assert board_fit(cm, "mega").state_bytes == T.measure(cm, tg).state_bytes


def test_target_without_its_toolchain_names_the_packages(
    tmp_path: Path, capsys, monkeypatch
) -> None:
    import wnchl.targets.registry as reg

    path = _policy().save(tmp_path / "p.policy")
    real = shutil.which
    monkeypatch.setattr(reg.shutil, "which", lambda t: None if t.startswith("avr") else real(t))
    out = tmp_path / "never"
    assert main(["export", str(path), "--out", str(out), "--target", "atmega328p"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "apt-get install gcc-avr avr-libc simavr libsimavr-dev libelf-dev" in err
    assert "brew tap osx-cross/avr && brew install avr-gcc simavr" in err
    assert not out.exists()  # refused before anything was written
