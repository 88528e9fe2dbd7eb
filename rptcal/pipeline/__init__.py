"""The main job in one command: every stage from raw data to bundle, runs and report."""

from rptcal.pipeline.project import Project, load_project

__all__ = ["Project", "load_project"]
