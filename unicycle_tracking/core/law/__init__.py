"""The tracking laws and what is proved or checked about them, without ROS.

- `cascade`: the tracking error (17) and the cascade law (19)-(23);
- `baselines`: the Kanayama and linear cascaded laws, for comparison;
- `registry`: the laws by name, behind one signature, with their gains;
- `alpha_dot`: alpha' from the measured motion (`alpha_dot: measured`);
- `bounds`: the bounds of Sec. 3.2.4; `sampling`: the sampled loop's limit;
- `slip`: skid-steer slip compensation.
"""
