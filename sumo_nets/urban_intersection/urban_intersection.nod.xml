<?xml version="1.0" encoding="UTF-8"?>
<nodes xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/nodes_file.xsd">
    <node id="centre" x="0.00" y="0.00" type="traffic_light" radius="10.0"/>
    <node id="north" x="0.00" y="250.00" type="dead_end"/>
    <node id="east" x="250.00" y="0.00" type="dead_end"/>
    <node id="south" x="0.00" y="-250.00" type="dead_end"/>
    <node id="west" x="-250.00" y="0.00" type="dead_end"/>
</nodes>
