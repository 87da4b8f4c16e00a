"""The camera twin: the world rendered from the robot's camera pose, served as an MJPEG stream.

`renderer` draws frames with the same pinhole model the perception back-projects with;
`mjpeg` serves JPEG frames as multipart/x-mixed-replace over HTTP on 127.0.0.1; `twin` runs the
render loop at a fixed rate against a world and switches the stream's faults (frozen, lost,
stalled) at run time.
"""
