"""The ``suspension-fatigue`` command line tool (pipelines, studies, replay, reports)."""
__version__ = '0.1.0'
