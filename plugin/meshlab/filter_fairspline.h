/****************************************************************************
* fairspline: MeshLab bridge plugin                                          *
* Copyright (C) fairspline contributors. GPL-3.0-or-later.                   *
*                                                                            *
* The filters, their info texts and parameters are generated at build time   *
* from the Python catalogue (fairspline.app.catalogue) into                  *
* fairspline_catalogue.h. applyFilter hands the current layer to the Python *
* engine (fairspline_bridge.h: in pymeshlab's own interpreter, else as       *
*   <python> -m fairspline.doors.bridge <filter> --input --output --params --report *
* on PLY files) and adds the layers it returns as new mesh layers. The input *
* layer is only read.                                                        *
*                                                                            *
* One source, three flavours (scripts/install-meshlab-plugin builds each):   *
*   2020.09  FAIRSPLINE_MESHLAB_API=2020, float: Debian's MeshLab 2020.09    *
*            (MeshFilterInterface)                                           *
*   single   FAIRSPLINE_MESHLAB_API=2022, float: the MeshLab 2025.07 GUI     *
*   double   FAIRSPLINE_MESHLAB_API=2022, double: the pymeshlab 2025.7 wheel *
*            (FilterPlugin; the filters' output values become pymeshlab's    *
*            result dict)                                                    *
****************************************************************************/
#ifndef FILTER_FAIRSPLINE_H
#define FILTER_FAIRSPLINE_H

#include "fairspline_compat.h"  // FAIRSPLINE_MESHLAB_API and the MeshLab interface headers

#include <QObject>
#include <QString>
#include <QStringList>

#if FAIRSPLINE_MESHLAB_API >= 2022

class FilterFairsplinePlugin : public QObject, public FilterPlugin
{
	Q_OBJECT
	MESHLAB_PLUGIN_IID_EXPORTER(FILTER_PLUGIN_IID)
	Q_INTERFACES(FilterPlugin)

public:
	FilterFairsplinePlugin();

	QString pluginName() const override;
	QString filterName(ActionIDType filter) const override;
	QString pythonFilterName(ActionIDType filter) const override;
	QString filterInfo(ActionIDType filter) const override;
	FilterClass getClass(const QAction *a) const override;
	FilterArity filterArity(const QAction *) const override;
	int getPreConditions(const QAction *) const override;
	int postCondition(const QAction *) const override;
	RichParameterList initParameterList(const QAction *, const MeshModel &m) override;
	std::map<std::string, QVariant> applyFilter(
		const QAction *action, const RichParameterList &par, MeshDocument &md,
		unsigned int &postConditionMask, vcg::CallBackPos *cb) override;
};

#else

class FilterFairsplinePlugin : public QObject, public MeshFilterInterface
{
	Q_OBJECT
	MESHLAB_PLUGIN_IID_EXPORTER(MESH_FILTER_INTERFACE_IID)
	Q_INTERFACES(MeshFilterInterface)

public:
	FilterFairsplinePlugin();

	QString pluginName() const override;
	QString filterName(FilterIDType filter) const override;
	QString filterInfo(FilterIDType filter) const override;
	QString filterScriptFunctionName(FilterIDType filter) override;
	FilterClass getClass(QAction *a) override;
	FILTER_ARITY filterArity(QAction *) const override;
	int getPreConditions(QAction *) const override;
	int postCondition(QAction *) const override;
	void initParameterSet(QAction *, MeshModel &m, RichParameterList &par) override;
	bool applyFilter(QAction *action, MeshDocument &md, const RichParameterList &par,
	                 vcg::CallBackPos *cb) override;
};

#endif

/** The outcome of this process's last run as JSON, for fairspline.doors.pymeshlab (through ctypes):
 *  {"ok": true, "measures": {...}, "layer_ids": [...]} or {"ok": false, "kind": "bad_input" |
 *  "internal" | "cancelled", "error": "..."}; "" before the first run. pymeshlab's result dict can hold
 *  numbers only, so the door takes the strings and nested measures from here. */
extern "C" __attribute__((visibility("default"))) const char *fairspline_last_report();

#if FAIRSPLINE_MESHLAB_API >= 2022
/** Points std::cout and std::cerr back at the process's stdout and stderr and restores Qt's default
 *  message handler. pymeshlab 2025.7.post1 redirects them into a buffer while a filter runs and does
 *  not undo it when the filter throws, which silenced print_filter_parameter_list & co. for the rest
 *  of the process; fairspline.doors.pymeshlab calls this after a failed filter. */
extern "C" __attribute__((visibility("default"))) void fairspline_restore_std_streams();
#endif

#endif
