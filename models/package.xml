<?xml version="1.0"?>
<package format="2">
  <name>exo_drake</name>
  <version>0.1.0</version>
  <description>ExoMotus-X2 exoskeleton model and parameters for exo_drake.</description>
  <maintainer email="exo_drake@localhost">exo_drake</maintainer>
  <license>BSD-3-Clause</license>
</package>
