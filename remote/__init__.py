"""A controller outside the master's process: the wire format and a reference remote.

``python -m pendulum3d.remote CONTROLLER [--port P]`` serves one of the package's control
laws over UDP to the RemoteController bridge FMU (docs/realtime.md); :mod:`.wire` is the
format both ends speak.
"""
