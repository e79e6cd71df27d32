<?xml version="1.0"?>
<robot name="planar2">
  <link name="world">
  <link name="base"/>
</robot>
