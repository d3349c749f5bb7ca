from setuptools import find_packages, setup

PACKAGE = 'interscene_scheduler'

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
    description='Scheduler and the end-to-end plan command',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'evaluate = interscene_scheduler.scene_eval:main',
            'plan = interscene_scheduler.plan_cli:main',
            'planner = interscene_scheduler.planner_node:main',
            'scheduler = interscene_scheduler.scheduler_node:main',
        ],
    },
)
