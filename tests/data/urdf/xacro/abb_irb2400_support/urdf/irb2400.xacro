<?xml version="1.0" ?>
<!-- zdpin test data: ros-industrial/abb abb_irb2400_support/urdf/irb2400.xacro at 77db19bdb098. Licence: Apache-2.0 (ros-industrial/abb). -->

<robot name="abb_irb2400" xmlns:xacro="http://ros.org/wiki/xacro">
	<xacro:include filename="$(find abb_irb2400_support)/urdf/irb2400_macro.xacro"/>
	<xacro:abb_irb2400 prefix=""/>
</robot>
