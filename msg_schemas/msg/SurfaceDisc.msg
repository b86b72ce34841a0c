# A Scale-Like Disc (SLD): a flat disc standing for one patch of the surface to cover.
# Frame: the planning frame (the header of the message that carries the disc).

# Centre of the disc [m].
geometry_msgs/Point centre
# Unit normal pointing out of the fixture, towards the side the tool comes from.
# The tool approaches along -normal.
geometry_msgs/Vector3 normal
# Radius [m].
float64 radius
# Area of surface the disc stands for [m^2]; coverage is weighted by it.
float64 area
