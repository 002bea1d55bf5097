<?xml version="1.0"?>
<package format="2">
  <name>drake_metaloco</name>
  <version>0.1.0</version>
  <description>SpotMicro quadruped model for drake_metaloco.</description>
  <maintainer email="drake-metaloco@example.org">drake_metaloco developers</maintainer>
  <license>MIT</license>
</package>
