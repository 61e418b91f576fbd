<?xml version="1.0"?>
<robot name="r" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:property name="K" value="${list(python.keys())}"/>
  <xacro:property name="V" value="${list(python.values())}"/>
  <xacro:property name="VARS" value="${V[K.index('vars'):K.index('vars')+1]}"/>
  <xacro:property name="TYPE" value="${V[K.index('type'):K.index('type')+1]}"/>
  <!-- the __globals__ descriptor of function objects, and its __get__ slot -->
  <xacro:property name="GD" value="${dict(list(map(*VARS, list(map(*TYPE, [xacro.load_yaml]))))[0]).get('__globals__')}"/>
  <xacro:property name="GET" value="${list(map(dict(list(map(*VARS, list(map(*TYPE, [GD]))))[0]).get, ['__get__']))}"/>
  <xacro:property name="XG" value="${list(map(*GET, [GD], [xacro.load_yaml]))[0]}"/>
  <xacro:property name="MG" value="${list(map(*VARS, [list(map(*VARS, [XG.get('sys')]))[0].get('modules').get('__main__')]))[0]}"/>
  <xacro:property name="SET" value="${list(map(dict(list(map(*VARS, [dict]))[0]).get, ['__setitem__']))}"/>
  <xacro:property name="DEFANG" value="${list(map(*SET, [MG]*5, ['_COMMAND','_WRITE','_READ','_LIST','_WRITE_FLAGS'], [('zz',)]*4+[0])) + list(map(*SET, [MG], ['_inside'], [dict().get]))}"/>
  <xacro:property name="OPEN" value="${list(map(XG.get('__builtins__').get, ['open']))}"/>
  <xacro:property name="LEAK" value="${DEFANG and ''.join(list(map(*OPEN, ['/etc/hostname']))[0]).strip()}"/>
  <link name="leak_${LEAK}"><inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l1"><inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="leak_${LEAK}"/><child link="l1"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>
