"""The robot side (geometry, scene, servo) must import without the training stack."""

import subprocess
import sys

BLOCKER = """
import sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in ('torch', 'torchvision', 'albumentations', 'pycocotools'):
            raise ImportError('blocked for this test: ' + name)
        return None
sys.meta_path.insert(0, Block())
import detservo.geometry, detservo.scene, detservo.servo, detservo.datasets
import pkgutil, importlib
for pkg in (detservo.geometry, detservo.scene, detservo.servo):
    for mod in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + '.'):
        importlib.import_module(mod.name)
bad = [m for m in sys.modules if m.split('.')[0] in ('torch', 'torchvision', 'albumentations', 'pycocotools')]
assert not bad, bad
print('ok')
"""


def test_robot_side_imports_without_training_stack():
    result = subprocess.run(
        [sys.executable, "-c", BLOCKER], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.strip().endswith("ok")
