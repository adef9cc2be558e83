<?xml version="1.0" encoding="UTF-8"?>
<nodes xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/nodes_file.xsd">
    <node id="n0" x="0.00" y="0.00" type="dead_end"/>
    <node id="n1" x="550.00" y="350.00" type="priority"/>
    <node id="n2" x="855.00" y="630.00" type="priority"/>
    <node id="n3" x="1333.11" y="891.60" type="priority"/>
    <node id="n4" x="1897.86" y="993.74" type="dead_end"/>
</nodes>
