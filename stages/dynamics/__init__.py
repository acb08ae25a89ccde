"""The ``dynamics`` stage: contact-consistent inverse dynamics of a robot trajectory.

The computation lives in ``stages.robot.dynamics`` (shared with the retarget stage); this
package holds the stage (``stage``) and its plot (``plots``). See docs/dynamics.md.
"""
