"""colcon (from PyPI) builds the workspace into the layout a ROS 2 user gets."""

from pathlib import Path
import subprocess
import sys

REPO = Path(__file__).resolve().parents[1]
EXECUTABLES = {"heli_sim": ["plant"],
               "heli_control": ["observer", "trajectory", "controller", "monitor", "recorder",
                                "player", "offline_sim"]}


def test_colcon_build_gives_the_ros_install_layout(tmp_path):
    build, install = tmp_path / "build", tmp_path / "install"
    r = subprocess.run(["bash", str(REPO / "scripts/colcon_build.sh"), str(build), str(install)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    assert (install / "setup.bash").is_file()
    for pkg, exes in EXECUTABLES.items():
        for exe in exes:
            assert (install / pkg / "lib" / pkg / exe).is_file(), f"{pkg}/{exe} missing"
        assert (install / pkg / "share" / pkg / "package.xml").is_file()
        index = install / pkg / "share" / "ament_index" / "resource_index" / "packages"
        assert (index / pkg).exists()
    assert (install / "heli_sim" / "share" / "heli_sim" / "config" / "helicopter.yaml").exists()
    # Sourced, the ament index finds the packages and an installed executable runs from there.
    script = (f"source {install}/setup.bash && "
              f"{sys.executable} -c 'from ament_index_python.packages import "
              f"get_package_share_directory as g; print(g(\"heli_control\"))' && "
              f"{install}/heli_control/lib/heli_control/offline_sim "
              f"--duration 0.2 --out {tmp_path}/run --quiet")
    r = subprocess.run(["bash", "-c", script], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert str(install / "heli_control" / "share" / "heli_control") in r.stdout
    assert (tmp_path / "run" / "metrics.json").exists()
