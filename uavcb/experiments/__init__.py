"""The study framework: what a study is, the grid of training runs it needs, the sweep runner
that trains them, and the statistics every study reports with.

``uavcb.studies`` holds the studies themselves (declarations); this package holds what they
share. Nothing here imports a study.
"""
