<?xml version="1.0"?>
<!-- A bulky cylinder carried with its axis out of the plane of motion: radius 0.2 m,
     length 0.8 m, 4 kg. Its axis is the link's z axis, so scenarios use axis = "z". -->
<robot name="bulky_cylinder">
  <link name="cylinder">
    <inertial>
      <mass value="4.0"/>
      <!-- ixx = iyy = m(3r² + L²)/12, izz = m r²/2 -->
      <inertia ixx="0.253333" ixy="0" ixz="0" iyy="0.253333" iyz="0" izz="0.08"/>
    </inertial>
    <collision>
      <geometry><cylinder radius="0.2" length="0.8"/></geometry>
    </collision>
  </link>
</robot>
