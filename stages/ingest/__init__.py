"""Readers that turn BVH, ASF/AMC, MCAP and ROS bags into the motion artifact.

One reader per module (``bvh``/``bvh_motion``, ``asf_amc``, ``ros``), the ``ingest`` stage
in ``stage`` picks one by suffix (``read``). The BVH writer for round trips is ``bvh_writer``;
ROS recordings are written by :mod:`stages.rosio.motion`. See docs/ingest.md.
"""
