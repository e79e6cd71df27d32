<?xml version="1.0"?>
<!-- An unexpanded xacro file saved as .urdf. -->
<robot name="planar2" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:property name="l1" value="0.5"/>
  <link name="world"/>
</robot>
