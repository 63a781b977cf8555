<?xml version="1.0"?>
<!-- The hardware box of the reference experiments: 0.36 m wide, 0.64 m tall, 1.0 m deep
     (depth along y, out of the plane of motion), 10 kg. -->
<robot name="hardware_box">
  <link name="box">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="10.0"/>
      <!-- Solid box: ixx = m(y²+z²)/12, iyy = m(x²+z²)/12, izz = m(x²+y²)/12 -->
      <inertia ixx="1.174667" ixy="0" ixz="0" iyy="0.449333" iyz="0" izz="0.941333"/>
    </inertial>
    <visual>
      <geometry><box size="0.36 1.0 0.64"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.36 1.0 0.64"/></geometry>
    </collision>
  </link>
</robot>
