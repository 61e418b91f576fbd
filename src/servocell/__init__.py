"""servocell: model, design, simulate and stress-test visual-servoing positioning cells.

The toolkit follows Li & Assadian, *Role of Uncertainty in Model Development and
Control Design for a Manufacturing Process*: a camera on one 6-joint robot watches a
tool held by a second robot, and cascaded controllers place the tool.

Sub-packages
------------
camera     pinhole and stereo camera models, distortion, field of view
robots     Denavit-Hartenberg kinematics, inverse kinematics, calibration, robot models
control    Youla design, classical IBVS
sim        batched simulation of continuous and sampled-data loops
scenarios  the registry of reproducible paper scenarios
"""

__version__ = "0.1.0"
