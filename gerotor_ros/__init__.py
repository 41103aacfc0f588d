"""gerotor_ros: condition monitoring of gerotor pumps driven through an idle gear set."""

__version__ = '0.1.0'
