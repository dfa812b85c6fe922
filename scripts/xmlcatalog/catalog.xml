<?xml version="1.0" encoding="UTF-8"?>
<!--
  Copyright 2026 hand_kinematics contributors
  SPDX-License-Identifier: Apache-2.0

  XML catalog (XML_CATALOG_FILES) mapping the ROS package.xml schema address to the local
  copies beside this file, so that xmllint validates package.xml without any network access.
-->
<catalog xmlns="urn:oasis:names:tc:entity:xmlns:xml:catalog">
  <rewriteURI uriStartString="http://download.ros.org/schema/" rewritePrefix="./"/>
  <rewriteSystem systemIdStartString="http://download.ros.org/schema/" rewritePrefix="./"/>
</catalog>
