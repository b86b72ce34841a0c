# Wall-clock time of one planning stage.

# Stage name, e.g. "surface_discs", "favoured_placements", "optimization".
string stage
# Duration [s].
float64 duration
