<?xml version="1.0"?>
<robot name="table">
<link name="table"><inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0"/><inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.0001" iyz="0" izz="0.0001"/></inertial><visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><mesh filename="meshes/table.obj" scale="1 1 1"/></geometry><material name="c0.55 0.42 0.3 1"><color rgba="0.55 0.42 0.3 1"/></material></visual><collision><origin xyz="0 0 -0.02" rpy="0 0 0"/><geometry><box size="1.5 1.9 0.04"/></geometry></collision></link>
</robot>
