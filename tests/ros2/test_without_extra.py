"""Without the ros2 extra the package works, and ``detservo ros2`` says what to install."""

import subprocess
import sys

BLOCK_CYCLONEDDS = """
import sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] == 'cyclonedds':
            raise ImportError('not installed', name=name)
sys.meta_path.insert(0, Block())
from detservo.cli import main
sys.exit(main(['ros2', '--model', 'external', '--duration', '0']))
"""


def test_without_the_extra_the_command_says_what_to_install():
    r = subprocess.run([sys.executable, "-c", BLOCK_CYCLONEDDS], capture_output=True, text=True)
    assert r.returncode == 1
    assert r.stderr.strip() == (
        "error: the ros2 extra is not installed (cyclonedds missing): pip install 'detservo[ros2]'"
    )


def test_robot_side_imports_without_the_extra():
    code = BLOCK_CYCLONEDDS.split("from detservo.cli")[0] + (
        "import detservo.servo.api, detservo.sim.simulation, detservo.ros2.config\nprint('ok')"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
