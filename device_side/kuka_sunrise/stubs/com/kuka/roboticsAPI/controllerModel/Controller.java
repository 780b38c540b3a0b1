package com.kuka.roboticsAPI.controllerModel;

/** Stub: the Sunrise cabinet (KST: getController("KUKA_Sunrise_Cabinet_1")). */
public class Controller {
}
