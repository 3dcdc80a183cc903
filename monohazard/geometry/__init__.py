"""Geometry at the bottom of the stack: camera models, rigid transforms, input validators.

Nothing here imports any other monohazard package.
"""
