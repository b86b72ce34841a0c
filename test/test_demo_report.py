"""The demo's outside view of what the tool swept, against hand-computed cases."""

from bpo_ros.cli.demo_report import swept_discs
import numpy as np


def test_a_tool_line_sweeps_exactly_the_discs_it_crosses_in_contact():
    # Five discs of radius 2 cm on a table at z = 0.75, 10 cm apart along x; disc 4 tilted.
    centres = np.array([[0.1 * k, 0.0, 0.75] for k in range(5)])
    normals = np.tile([0.0, 0.0, 1.0], (5, 1))
    normals[4] = [1.0, 0.0, 0.0]
    x = np.linspace(-0.05, 0.45, 5001)
    # In contact (5 mm above) over discs 0 and 1, lifted 5 cm over disc 2, 3 cm to the
    # side of disc 3 (outside its 2 cm radius), in contact above the tilted disc 4 (whose
    # plane is x = 0.4: only points within 1 cm of that plane and 2 cm of its centre).
    z = np.where(x < 0.15, 0.755, np.where(x < 0.25, 0.80, 0.755))
    y = np.where((x > 0.25) & (x < 0.35), 0.03, 0.0)
    tool = np.column_stack([x, y, z])
    swept, contact = swept_discs(tool, centres, normals, radius=0.02)
    assert swept.tolist() == [True, True, False, False, True]
    # Contact points: within 2 cm of disc 0 or 1 along x, plus the slice x in (0.39, 0.41)
    # where z - 0.75 = 5 mm <= 2 cm from disc 4's centre.
    expected = ((np.abs(x - 0.0) <= 0.02) | (np.abs(x - 0.1) <= 0.02)
                | (np.abs(x - 0.4) < 0.01))
    assert np.array_equal(contact, expected)
    # Chunking (2000 points) must not lose the last partial chunk.
    assert contact[-1] == expected[-1] and len(contact) == len(tool)
