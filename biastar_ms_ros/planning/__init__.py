"""Planning core of BiA*-MS: plain Python over numpy/scipy/osqp, no ROS imports."""
