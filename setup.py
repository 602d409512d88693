"""Build script of the biped_control ament_python package."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'biped_control'

# One entry per executable, 'name = module:function'. They are installed to
# lib/biped_control/ (see setup.cfg), which is where `ros2 run biped_control <name>` looks.
console_scripts = [
    # The pipeline (DESIGN.md section 2).
    # The long-starting ones through biped_control.entry: Ctrl-C while importing is exit 130.
    'trajectory_planner = biped_control.entry:trajectory_planner',
    'computed_torque_controller = biped_control.entry:computed_torque_controller',
    'mujoco_plant = biped_sim.entry:mujoco_plant',
    'bag_recorder = biped_control.cli.bag_recorder:main',
    'topic_echo = biped_control.cli.topic_echo:main',
    'biped_launch = biped_control.entry:biped_launch',
    'biped_bag = biped_control.cli.bag:main',
    # Tools on the pure core.
    'biped_closed_loop = biped_sim.cli.closed_loop:main',
    'biped_workspace = biped_control.cli.workspace:main',
    'biped_urdf = biped_control.cli.urdf:main',
    'biped_report = biped_sim.cli.report:main',
    'biped_study = biped_sim.cli.study:main',
    'biped_floating = biped_sim.cli.floating:main',
    'biped_view = biped_control.cli.view:main',
]


def share_files(subdir, patterns):
    """Return a data_files entry installing subdir/<patterns> to share/<package>/subdir."""
    files = sorted({path for pattern in patterns for path in glob(f'{subdir}/{pattern}')})
    return [(f'share/{package_name}/{subdir}', files)] if files else []


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*', 'bench', 'bench.*', 'launch', 'tools']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        *share_files('config', ['*.yaml', '*.xml']),
        *share_files('config/studies', ['*.yaml']),
        *share_files('launch', ['*.py', '*.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='biped_control maintainers',
    maintainer_email='maintainers@example.com',
    description=(
        'ROS 2 pipeline reproducing Bharadwaj & Prateek (2019), "Kinematics and Dynamics of '
        'Lower Body of Autonomous Humanoid Biped Robot": quintic planner, Pinocchio '
        'computed-torque controller, MuJoCo plant.'),
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={'console_scripts': console_scripts},
)
