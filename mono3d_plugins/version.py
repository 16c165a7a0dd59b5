"""Package version and the versions of the mm stack it was verified on."""

__version__ = '0.1.0'

#: (distribution, minimum inclusive, maximum exclusive, what to install)
REQUIRED_MM_STACK = (
    ('mmengine', '0.10.0', '0.11.0', 'pip install "mmengine>=0.10,<0.11"'),
    ('mmcv', '2.0.0rc4', '2.2.0',
     'MMCV_WITH_OPS=1 pip install --no-build-isolation "mmcv==2.1.0" '
     '(source build with ops; see the README)'),
    ('mmdet', '3.0.0', '3.4.0', 'pip install "mmdet==3.3.0"'),
    ('mmdet3d', '1.4.0', '1.5.0', 'pip install "mmdet3d==1.4.0"'),
)
