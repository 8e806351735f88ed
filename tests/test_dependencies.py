"""
Every ROS package the code imports is declared: a wheel in setup.py and an exec_depend.

A message package imported only by a node (``visualization_msgs`` for ``/vbi/markers``) and
missing from the install list would pass every test in a venv that has it for other reasons and
fail on a fresh install.
"""

import ast
from pathlib import Path
import re
import xml.etree.ElementTree as ET

ROOT = Path(__file__).resolve().parents[1]
ROS_SUFFIXES = ('_msgs', '_srvs', '_interfaces')
#: What an imported module needs beyond its own package.
IMPLIED = {'rclpy.lifecycle': 'lifecycle_msgs'}


def _imported_ros_packages():
    found = set()
    for path in (ROOT / 'vbi_twin').rglob('*.py'):
        source = path.read_text()
        if not any(word in source for word in ('rclpy', *ROS_SUFFIXES)):
            continue                # names no ROS package: nothing to parse
        for node in ast.walk(ast.parse(source)):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                names = [node.module]
            for name in names:
                top = name.split('.')[0]
                if top == 'rclpy' or top.endswith(ROS_SUFFIXES):
                    found.add(top)
                for mod, pkg in IMPLIED.items():
                    if name == mod or name.startswith(mod + '.'):
                        found.add(pkg)
    return found


def test_every_imported_ros_package_is_a_wheel_and_an_exec_depend():
    imported = _imported_ros_packages()
    assert {'rclpy', 'std_msgs', 'visualization_msgs', 'lifecycle_msgs'} <= imported
    setup = (ROOT / 'setup.py').read_text()
    block = re.search(r'ROS_WHEELS = \[(.*?)\]', setup, re.S).group(1)
    wheels = set(re.findall(r"'ros-jazzy-([a-z0-9-]+)'", block))
    depends = {e.text for e in ET.parse(ROOT / 'package.xml').getroot().iter('exec_depend')}
    for pkg in sorted(imported):
        assert pkg.replace('_', '-') in wheels, f'{pkg}: no ros-jazzy wheel in ROS_WHEELS'
        assert pkg in depends, f'{pkg}: no <exec_depend> in package.xml'
