<?xml version="1.0"?>
<package format="2">
  <name>sonographer</name>
  <version>0.1.0</version>
  <description>Model files of sonographer: KUKA LBR iiwa 7 R800, linear ultrasound probe and holder, table, phantoms.</description>
  <maintainer email="sonographer@example.org">sonographer developers</maintainer>
  <license>BSD-3-Clause</license>
</package>
