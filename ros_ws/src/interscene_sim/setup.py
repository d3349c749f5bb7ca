from setuptools import find_packages, setup

PACKAGE = 'interscene_sim'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='InterScene maintainers',
    maintainer_email='maintainers@interscene.dev',
    description='MuJoCo simulator node, episode recorder and renderer',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'sim = interscene_sim.sim_node:main',
            'record = interscene_sim.recorder_node:main',
            'render = interscene_sim.render_cli:main',
        ],
    },
)
